"""``python -m derl_rnn.export RUN_DIR OUT_DIR [--onnx]``: a trained actor as a TensorFlow SavedModel.

A controller, a robot or another language should be able to run a trained policy with
TensorFlow alone (or ONNX Runtime, or LiteRT), without this package, its config or the
checkpoint's statistics. The SavedModel holds the actor and everything around it that the
evaluation ``Agent`` does too (``frozen_policy.FrozenPolicy``), frozen: observation masking
(``--mask-obs``), normalisation with the checkpoint's running statistics, one deterministic
action (the mean, or the argmax of a discrete policy) and clipping to the action space. The export
reads the run folder alone, the env's spaces from its ``spaces.json``: the exporting process needs
neither the env nor its package. Its two functions, also its signatures (which name the outputs):

    initial_state(batch_size: int32 scalar) -> state: float32 [batch, S], zeros
    step(obs: [batch, ...], state: float32 [batch, S])
        -> (action: float32 [batch, A] for a Box, int32 [batch] for a Discrete space, int32 [batch, A]
            for a MultiDiscrete or MultiBinary one; next_state: float32 [batch, S])

``obs`` is the env's raw observation, in its own dtype (the Box's: float64 for MuJoCo's envs, cast
to float32 inside), an integer for a Discrete space, uint8 pixels; for a Dict or Tuple space a
dict of its parts keyed by path (as ``envs.wrappers.FlatObs`` flattens it), which the signature
``step`` takes as inputs ``obs_KEY``. The state is the actor's inner state alone (S =
``policy.actor.state_size``): GRU h, LSTM [h | c], an ODE cell's or the CfC's x; an MLP carries
one zero it never reads, so every policy has the same interface. The critic is dropped:
training may feed the whole inner state back as an extra observation (``--seq-len 1``), but
the actor's action and next state depend on the actor's part only. A new episode starts from
``initial_state``. Each ``step`` is one env step with no loop inside (the fixed-step solvers'
sub-steps unroll in Python), the form that converts to ONNX and LiteRT; the adaptive dopri
solver has no such form and is refused. ``--onnx`` (``pip install -e ".[onnx]"``) also writes
``model.onnx``: the step graph, whose initial state is zeros of the ``state`` input's shape.

Bad input (not a run folder, a non-empty OUT_DIR, dopri): one line on stderr, exit status 2,
nothing written; the export is written next to OUT_DIR and renamed into place when complete.
"""

from __future__ import annotations

import os
import re
import shutil
import sys
import tempfile
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from derl_rnn.cells.registry import SOLVERS, ode_kinds
from derl_rnn.data.spaces import map_obs

if TYPE_CHECKING:  # TensorFlow loads only once the input is checked
    import tensorflow as tf

    from derl_rnn.analysis.frozen_policy import FrozenPolicy

PROG = "python -m derl_rnn.export"
ONNX_FILE = "model.onnx"
ONNX_OPSET = 17
EXPORTABLE_SOLVERS = tuple(s for s in SOLVERS if s != "dopri")


def env_obs_spec(parts: Any, space: gym.Space) -> tf.TensorSpec | dict[str, tf.TensorSpec]:
    """A batch of the observation ``parts`` (``spaces.obs_parts``) in the dtypes of ``space``, the
    env's observation space as ``envs.make_env`` gives it: what the env returns, fed as it is."""
    import tensorflow as tf

    leaves = space.spaces if isinstance(space, gym.spaces.Dict) else space
    return map_obs(lambda p, s: tf.TensorSpec((None, *p.shape), tf.as_dtype(s.dtype)), parts, leaves)


def exported_module(frozen: FrozenPolicy, obs_spec: tf.TensorSpec | dict[str, tf.TensorSpec]) -> tf.Module:
    """A ``tf.Module`` with ``initial_state(batch_size)`` and ``step(obs, state) -> (action, next_state)``:
    ``frozen.actor`` for a batch of observations of ``obs_spec`` (``env_obs_spec``; ``frozen`` casts them)."""
    import tensorflow as tf

    policy = frozen.policy
    size = max(policy.actor.state_size, 1)
    module = tf.Module(name="policy")
    trained = [
        w for layer in (policy.obs_encoder, policy.actor, *policy.pi_body, policy.pi_head) for w in layer.weights
    ]
    module.weights = [v.value for v in trained]  # tracked, so saved
    module.initial_state = tf.function(
        lambda batch_size: tf.zeros(tf.stack([batch_size, size])),
        input_signature=[tf.TensorSpec((), tf.int32, name="batch_size")],
        autograph=False,
    )
    module.step = tf.function(
        frozen.actor,
        input_signature=[obs_spec, tf.TensorSpec((None, size), tf.float32, name="state")],
        autograph=False,
    )
    return module


def input_name(key: str) -> str:
    """The signature's input that takes the part ``key`` of a dict observation: obs_KEY, a nested
    key's dots as underscores (obs for an observation of one part)."""
    return "obs_" + key.replace(".", "_") if key else "obs"


def signatures(module: tf.Module) -> dict[str, tf.types.experimental.PolymorphicFunction]:
    """The module's functions with named outputs: the SavedModel's signatures and the ONNX graph's
    names. A signature takes tensors only, so a dict observation's parts are inputs of their own,
    named ``obs_KEY`` (a nested key's dots as underscores)."""
    import tensorflow as tf

    obs_spec, state_spec = module.step.input_signature
    keys = sorted(obs_spec) if isinstance(obs_spec, dict) else [""]  # tf.nest's order
    leaves = [tf.TensorSpec(s.shape, s.dtype, name=input_name(k)) for k, s in zip(keys, tf.nest.flatten(obs_spec))]

    def step(*args):
        action, next_state = module.step(tf.nest.pack_sequence_as(obs_spec, list(args[:-1])), args[-1])
        return {"action": action, "next_state": next_state}

    return {
        "initial_state": tf.function(
            lambda n: {"state": module.initial_state(n)}, input_signature=module.initial_state.input_signature
        ),
        "step": tf.function(step, input_signature=[*leaves, state_spec], autograph=False),
    }


def export(run_dir: str, out_dir: str, onnx: bool = False) -> None:
    """Write the SavedModel (and ``model.onnx``) into ``out_dir``, which must not exist or be empty.
    Raises ValueError (one line) for bad input, before anything is written."""
    from derl_rnn.run_files.run_folder import read_config, read_spaces, require_run

    require_run(run_dir)
    if os.path.exists(out_dir) and not (os.path.isdir(out_dir) and not os.listdir(out_dir)):
        raise ValueError(f"OUT_DIR {out_dir!r} exists and is not an empty folder; give a new or empty one")
    cfg = read_config(run_dir)
    if cfg.policy in ode_kinds() and cfg.ode.solver not in EXPORTABLE_SOLVERS:
        raise ValueError(
            f"--solver {cfg.ode.solver!r} of {run_dir!r} cannot be exported (its adaptive loop has no fixed graph); "
            f"a run trained with {', '.join(EXPORTABLE_SOLVERS)} can"
        )
    if onnx:
        try:
            import tf2onnx
        except ImportError:
            raise ValueError('--onnx needs tf2onnx: pip install -e ".[onnx]"') from None
    import tensorflow as tf

    from derl_rnn.analysis.frozen_policy import FrozenPolicy, load_policy
    from derl_rnn.envs.spec import EnvSpec

    policy, obs_norm, _ = load_policy(run_dir)
    obs_spec = env_obs_spec(policy.parts, read_spaces(run_dir)[0])
    module = exported_module(FrozenPolicy(policy, obs_norm, EnvSpec.of(cfg)), obs_spec)
    parent, name = os.path.split(os.path.abspath(out_dir))
    os.makedirs(parent, exist_ok=True)
    remove_dead_exports(parent, name)
    tmp = tempfile.mkdtemp(prefix=f".{name}.{os.getpid()}.", dir=parent)  # renamed into place once complete
    try:
        os.chmod(tmp, 0o755)  # an ordinary folder once renamed, not mkdtemp's private one
        sigs = signatures(module)
        tf.saved_model.save(module, tmp, signatures=sigs)
        if onnx:
            step = sigs["step"]
            path = os.path.join(tmp, ONNX_FILE)
            tf2onnx.convert.from_function(step, step.input_signature, opset=ONNX_OPSET, output_path=path)
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def remove_dead_exports(parent: str, name: str) -> None:
    """The temporary folders that exports to ``name`` killed before their rename left (SIGKILL
    leaves no chance to clean up): each is named after its process, removed once that has ended."""
    for entry in os.listdir(parent):
        match = re.fullmatch(rf"\.{re.escape(name)}\.(\d+)\.\w+", entry)
        if match and not alive(int(match[1])):
            shutil.rmtree(os.path.join(parent, entry), ignore_errors=True)


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's
        return True
    return True


def main(argv: list[str] | None = None) -> int:
    from derl_rnn.cli import Parser  # its errors are one line, exit status 2
    from derl_rnn.system.quiet import import_tensorflow

    p = Parser(prog=PROG, doc=__doc__)
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder (config.json + checkpoint.npz)")
    p.add_argument("out_dir", metavar="OUT_DIR", help="where the SavedModel goes: a new or empty folder")
    p.add_argument("--onnx", action="store_true", help=f"also write {ONNX_FILE} (needs the onnx extra)")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    import_tensorflow()
    try:
        export(args.run_dir, args.out_dir, args.onnx)
    except ValueError as e:
        print(f"{PROG}: error: {e}", file=sys.stderr)
        return 2
    print(f"exported {args.run_dir} to {args.out_dir}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
