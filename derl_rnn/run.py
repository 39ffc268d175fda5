"""Command line: ``python -m derl_rnn.run --alg ppo --policy ltc``.

Every flag comes from one defaults table per algorithm (``DEFAULTS``), as in DERL;
``--help`` shows the table of the ``--alg`` given (PPO's if none). The resolved
config is written to ``RUN_DIR/config.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from types import SimpleNamespace

COMMON = dict(
    policy="mlp", critic="same", units=64, env="InvertedPendulum-v5", num_envs=16, total_steps=150_000,
    seed=0, logdir="runs", run_name="", resume="", asynchronous=False, save_every=1,
    norm_obs=True, norm_reward=False, mask_obs="", reward="env", control_penalty=0.2,
    solver="rk4", unfolds=6, grad="bptt", rtol=1e-3, atol=1e-3, cell_dt=1.0, jit=True,
)
DEFAULTS = {
    # CleanRL/DERL continuous-control PPO: 2048 steps per rollout (16 envs x 128), 10 epochs x 32 minibatches
    "ppo": dict(COMMON, steps_per_env=128, seq_len=1, lr=3e-4, adam_eps=1e-5, anneal_lr=True, gamma=0.99,
                gae_lambda=0.95, epochs=10, minibatches=32, clip=0.2, clip_vloss=True, vf_coef=0.5,
                ent_coef=0.0, max_grad_norm=0.5, norm_reward=True),
    # the blog: Acrobot, GRU 16, sequences of 10, one episode per update, RMSProp 0.01 x0.9/1000
    "reinforce": dict(COMMON, env="Acrobot-v1", policy="gru", critic="none", units=16, num_envs=1,
                      total_steps=500_000, norm_obs=False, steps_per_env=500, seq_len=10, lr=0.01,
                      lr_decay=0.9, lr_decay_every=1000, gamma=1.0, ent_coef=0.01, clip_norm=5.0,
                      save_every=10),
}
ALGS = tuple(DEFAULTS)
# Per-policy changes to an algorithm's table, for flags not given. The ODE cells: the report's 16
# neurons; at PPO's 3e-4 a 16-unit LTC reached a mean length of 414 in 100k steps, at 1e-3 950 by 61k.
ODE_CELLS = ("ltc", "ltc_tanh", "ctrnn", "node", "rnnode")  # cells.ODE_CELLS, without importing TensorFlow
POLICY_DEFAULTS = {"ppo": {kind: dict(units=16, lr=1e-3) for kind in ODE_CELLS}, "reinforce": {}}
HELP = {
    "policy": "actor network: mlp or a cell kind", "critic": "same | none | a policy kind",
    "units": "width (MLP: 2 layers of it)",
    "env": "gymnasium id, or 'module:EnvName-v0'", "num_envs": "parallel envs in the vector env",
    "total_steps": "env steps to train for", "logdir": "parent folder of run folders",
    "run_name": "run folder name ('' = env-alg-policy-seed-time)", "resume": "RUN_DIR to continue",
    "asynchronous": "subprocess vector env", "save_every": "checkpoint every N updates",
    "mask_obs": "observation indices to zero, e.g. 1,3", "reward": "env | cartpole-report",
    "control_penalty": "q of the report's reward 1 - q*u^2", "steps_per_env": "rollout length per env "
    "(reinforce: the cap on one episode)", "seq_len": "L: 1 = inner states as observations, >1 = BPTT "
    "over chunks", "cell_dt": "env-step length the ODE cells integrate over",
    "jit": "XLA-compile the act step and the PPO update (not the update for dopri + bptt)",
}
POSITIVE = ("units", "num_envs", "total_steps", "save_every", "steps_per_env", "seq_len", "unfolds", "epochs",
            "minibatches", "lr", "rtol", "atol", "cell_dt", "clip", "clip_norm", "max_grad_norm",
            "lr_decay_every", "adam_eps")
NON_NEGATIVE = ("control_penalty", "ent_coef", "vf_coef", "gamma", "gae_lambda", "lr_decay")


def str2bool(text: str) -> bool:
    value = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}.get(text.lower())
    if value is None:
        raise argparse.ArgumentTypeError(f"{text!r} is not a boolean (true/false)")
    return value


def positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number >= 1")
    return int(text)


class Parser(argparse.ArgumentParser):
    def error(self, message: str):
        """One line, exit status 2."""
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser(alg: str, policy: str | None = None, suppress: bool = False) -> Parser:
    p = Parser(prog="python -m derl_rnn.run", description=__doc__.split("\n")[0],
               formatter_class=argparse.ArgumentDefaultsHelpFormatter,
               argument_default=argparse.SUPPRESS if suppress else None)
    p.add_argument("--alg", choices=ALGS, **({} if suppress else {"default": alg}))
    defaults = dict(DEFAULTS[alg])
    defaults.update(POLICY_DEFAULTS[alg].get(policy or defaults["policy"], {}))
    for key, default in defaults.items():
        kind = str2bool if isinstance(default, bool) else type(default)
        kw = {} if suppress else {"default": default}
        p.add_argument("--" + key.replace("_", "-"), type=kind, help=HELP.get(key, " "), **kw)
    return p


def parse(argv: list[str]) -> tuple[SimpleNamespace, set[str]]:
    """-> (config, names of the flags given explicitly)."""
    pre = Parser(add_help=False)
    pre.add_argument("--alg", default="ppo")
    pre.add_argument("--policy")
    known = pre.parse_known_args(argv)[0]
    alg, policy = known.alg, known.policy
    if alg not in ALGS:
        build_parser("ppo").error(f"--alg {alg!r} is unknown; choose from {', '.join(ALGS)}")
    cfg = build_parser(alg, policy).parse_args(argv)
    given = set(vars(build_parser(alg, policy, suppress=True).parse_args(argv)))
    return SimpleNamespace(**vars(cfg)), given


def validate(cfg: SimpleNamespace) -> None:
    from derl_rnn.envs import REWARDS
    from derl_rnn.policy import POLICY_KINDS
    for name in POSITIVE:
        if hasattr(cfg, name) and not getattr(cfg, name) > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {getattr(cfg, name)}")
    for name in NON_NEGATIVE:
        if hasattr(cfg, name) and getattr(cfg, name) < 0:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(cfg, name)}")
    if cfg.policy not in POLICY_KINDS:
        raise ValueError(f"--policy {cfg.policy!r} is unknown; choose from {', '.join(POLICY_KINDS)}")
    critics = ("same", "none", *POLICY_KINDS)
    if cfg.critic not in critics:
        raise ValueError(f"--critic {cfg.critic!r} is unknown; choose from {', '.join(critics)}")
    if cfg.alg == "ppo" and cfg.critic == "none":
        raise ValueError("--critic none is not allowed with --alg ppo (PPO needs a value function)")
    if cfg.reward not in REWARDS:
        raise ValueError(f"--reward {cfg.reward!r} is unknown; choose from {', '.join(REWARDS)}")


def make_run_dir(cfg: SimpleNamespace) -> str:
    name = cfg.run_name or f"{cfg.env.replace(':', '_')}-{cfg.alg}-{cfg.policy}-s{cfg.seed}-" \
                           f"{time.strftime('%Y%m%d-%H%M%S')}"
    run_dir = os.path.join(cfg.logdir, name)
    if os.path.exists(os.path.join(run_dir, "config.json")):
        raise ValueError(f"run folder {run_dir!r} already exists; use --resume {run_dir} or another --run-name")
    return run_dir


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    cfg, given = parse(argv)
    from derl_rnn import checkpoint
    from derl_rnn.trainer import Trainer, write_config
    resume = bool(cfg.resume)
    try:
        if resume:
            run_dir = cfg.resume
            if not checkpoint.is_run(run_dir):
                raise ValueError(f"--resume {run_dir!r} is not a run folder (it needs config.json "
                                 "and checkpoint.npz)")
            changed = given - {"resume", "total_steps", "alg"}
            if changed:
                raise ValueError(f"--{sorted(changed)[0].replace('_', '-')} cannot change when resuming; "
                                 "only --total-steps can")
            saved = checkpoint.read_config(run_dir)
            saved.total_steps = cfg.total_steps if "total_steps" in given else saved.total_steps
            cfg = saved
        else:
            validate(cfg)
            run_dir = make_run_dir(cfg)
        trainer = Trainer(cfg, run_dir)  # builds envs and policy: bad input fails here, before any file
    except ValueError as e:
        print(f"python -m derl_rnn.run: error: {e}", file=sys.stderr)
        return 2
    os.makedirs(run_dir, exist_ok=True)
    write_config(cfg, run_dir)
    print(f"run folder: {run_dir}  (tensorboard --logdir {cfg.logdir})", file=sys.stderr)
    try:
        trainer.train(resume=resume)
    except FloatingPointError as e:
        print(f"python -m derl_rnn.run: error: {e} (policy {cfg.policy}, solver {cfg.solver}, "
              f"step {trainer.step})", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
