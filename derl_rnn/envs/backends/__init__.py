"""The vector-env backends, each behind ``base``'s interface (``reset``, ``step -> VecStep``):
``serial``, ``subprocess`` (``--vec-env async``), ``envpool`` and ``mujoco_batch``. Which one a run
uses is chosen above them, in ``envs.vec_env``."""
