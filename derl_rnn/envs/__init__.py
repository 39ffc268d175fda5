"""The envs a run trains on, one module a room; nothing here imports TensorFlow (env subprocesses
import this package too):

- ``spec``: ``EnvSpec``, the env and its options, made once from the config and passed whole;
- ``make``: one env as a backend steps it (``make_base_env``) and as the policy sees it (``make_env``);
- ``wrappers``: the report's reward, a Dict or Tuple observation flattened, the previous action
  and reward, MiniGrid's three navigation actions;
- ``user_wrappers``: the user's wrappers (``--env-wrappers``), imported and put around the env;
- ``backends``: the backends that step the envs, each behind ``backends.base``'s interface
  (``reset``, ``step -> VecStep``): ``serial``, ``subprocess`` (async), ``envpool``, ``mujoco_batch``;
- ``vec_env``: the choice among them (``--vec-env``), above them all;
- ``pipeline``: ``EnvPipeline``, the training's view above every backend: the reward, the mask,
  the extras, the episode statistics and the checks, once;
- ``normalizers``: the observation and reward statistics that travel with the checkpoint.
"""
