"""Every setting of a training run, typed and documented in one place, without TensorFlow.

A run is described by one dataclass: ``PPOConfig`` or ``ReinforceConfig``, both a
``TrainConfig`` (env, policy, run folder) with the ODE cells' ``OdeOptions`` inside.
Each field carries its help text and its bounds in its metadata (``system.fields``); the command line
(``derl_rnn.cli``), ``--help``, ``config.json``, the launcher and the experiments all
derive from these classes, and construction validates every value (``ValueError``
naming the flag, the value and what is allowed).

    from derl_rnn.config import PPOConfig
    cfg = PPOConfig(policy="ltc")          # ODE cells: 16 units and lr 1e-3 unless given
    cfg = with_preset("cartpole-report", policy="ltc", units=32)   # named settings (derl_rnn/presets/)
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

from derl_rnn.cells.registry import DEFAULT_UNFOLDS, GRADS, SOLVERS, dt_kinds, ode_kinds, policy_kinds, wired_kinds
from derl_rnn.cells.wiring import WIRINGS
from derl_rnn.presets import PRESETS
from derl_rnn.system.cpu import parse_cores
from derl_rnn.system.fields import check_fields, listing, option

# the cell kinds and their options are the registry's; the rest of the choices are named here,
# so that the command line can check them before TensorFlow loads
REWARDS = ("env", "cartpole-report")
# the backends that step the runner's envs (derl_rnn.envs.vec_env), and auto's choice among them
VEC_ENVS = ("auto", "serial", "async", "envpool", "mujoco")
# the envs the mujoco backend restates, and from how many envs it steps them faster than serial
MUJOCO_BATCH_ENVS = ("InvertedPendulum-v5", "InvertedDoublePendulum-v5")
MUJOCO_BATCH_FROM = 16
# config.json's format (a file without the field is format 1); format 3 is read too, its four backend
# flags as the one --vec-env that replaced them, since every other field kept its meaning
CONFIG_FORMAT = 4


def critic_kinds() -> tuple[str, ...]:
    return ("same", "shared", "none", *policy_kinds())


def env_field(default: str) -> Any:
    return option(
        default,
        "gymnasium id, or 'module:EnvName-v0' for your own registered env. An observation (or part) that is a "
        "uint8 Box(0, 255) of rank 2-4 is an image for a CNN, any side: a grayscale frame, one frame (channels "
        "first where the first axis alone is the smallest, as SB3 reads it, else channels last) or a stack of frames",
    )


def policy_field(default: str) -> Any:
    return option(
        default, "actor network: mlp, gru, lstm, cfc, lmu (Legendre memory unit) or an ODE cell", choices=policy_kinds
    )


def critic_field() -> Any:
    return option(
        None,
        "critic network: same (the actor's kind, own weights), shared (a value head on the actor's own core, "
        "whose memory the value loss then trains too), none, or a policy kind "
        "(the default follows --policy and --alg: gru for a PPO ltc)",
        choices=critic_kinds,
        kind=str,
    )


@dataclasses.dataclass(frozen=True)
class OdeOptions:
    """How a continuous-time cell integrates over one env step (ignored by mlp, gru and lstm; cfc and
    lmu, which have no solver, take only ``dt``)."""

    solver: str = option(
        "auto",
        "ODE solver: fixed-step euler/rk4, the LTC's fused semi_implicit, or adaptive dopri; "
        "auto: semi_implicit for ltc and ltc_synaptic (rk4 with --grad adjoint), rk4 for the other cells",
        choices=SOLVERS,
    )
    unfolds: int | None = option(
        None,
        f"solver sub-steps per env step (dopri: sets its first step, dt/unfolds); default {DEFAULT_UNFOLDS}, "
        "3 for ltc's auto solver",
        low=1,
        kind=int,
    )
    grad: str = option(
        "bptt", "gradient through the solver: bptt (autodiff) or adjoint (constant memory)", choices=GRADS
    )
    rtol: float = option(1e-3, "dopri's relative tolerance", low=0, low_open=True)
    atol: float = option(1e-3, "dopri's absolute tolerance", low=0, low_open=True)
    dt: float = option(
        1.0,
        "length of one env step in the cells' time (cfc: its elapsed time t; lmu: its window is 64/dt steps)",
        low=0,
        low_open=True,
        flag="cell-dt",
    )

    def __post_init__(self) -> None:
        check_fields(self)
        if self.solver == "semi_implicit" and self.grad == "adjoint":
            raise ValueError(
                "--grad adjoint needs --solver euler, rk4 or dopri; 'semi_implicit' is not the "
                "flow of an ODE, so it has no continuous adjoint"
            )


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """What every algorithm shares: the env, the policy, the run folder, logging and checkpoints.

    ``units``, ``lr`` and ``critic`` left at None take the policy's default from ``POLICY_DEFAULTS``:
    the policy kind's values over the ODE cells' ("ode") where it is one, over every kind's ("*")."""

    alg: ClassVar[str]
    needs_critic: ClassVar[bool] = True
    # what a resumed run may change: how long it trains, where its envs step (every backend but
    # envpool gives the same steps; cli refuses a change to or from it) and on how many threads and
    # which cores (the same numbers with any)
    RESUME_MAY_CHANGE: ClassVar[tuple[str, ...]] = ("total_steps", "vec_env", "threads", "cores")
    POLICY_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {"*": {"units": 64, "lr": 3e-4, "critic": "same"}}

    env: str = env_field("InvertedPendulum-v5")
    env_kwargs: dict = option(
        {}, "keyword arguments of the env's constructor, as JSON, e.g. '{\"size\": 11}' (passed to gym.make)"
    )
    env_wrappers: list = option(
        [],
        'gymnasium wrappers put around the env in order after gym.make, as JSON: a list of "module:Class" or '
        '{"module:Class": {kwargs}}, e.g. \'["minigrid.wrappers:ViewSizeWrapper"]\'',
    )
    policy: str = policy_field("mlp")
    critic: str | None = critic_field()
    units: int | None = option(None, "width (MLP: two layers of it)", low=1, kind=int)
    head_units: list = option(
        [],
        "ReLU layers between the core and each head, the policy's and the value's each their own, as JSON, "
        "e.g. '[512, 512]' (as the reference recurrent PPO reads its LSTM); [] = the heads read the core",
    )
    num_envs: int = option(16, "envs in the vector env", low=1)
    vec_env: str = option(
        "auto",
        "where the envs step: serial (one after another in this process), async (each in a subprocess, "
        "gymnasium's AsyncVectorEnv: for slow envs), envpool (EnvPool's C++ envs, the envpool extra; other "
        "episodes for a seed), mujoco (the MuJoCo cart-poles as one batch of MuJoCo data, without gymnasium's "
        f"Python); auto: mujoco where it is faster ({' and '.join(MUJOCO_BATCH_ENVS)}, from {MUJOCO_BATCH_FROM} "
        "envs, without --obs-extras or --env-wrappers), else serial. All but envpool give the same numbers",
        choices=VEC_ENVS,
    )
    threads: int = option(
        1,
        "TensorFlow's intra- and inter-op threads, set when the run starts (0 = one per core); 1 unless a preset "
        "says (minigrid-memory: 2): a small net's update is slower on two, a GRU 256's faster (update_vs_jax.py)",
        low=0,
    )
    cores: str = option("", "the cores the run and what it starts run on, e.g. 0 or 2,3 ('' = where the OS puts them)")
    total_steps: int = option(150_000, "env steps to train for", low=1)
    steps_per_env: int = option(128, "rollout length per env and update", low=1)
    seq_len: int = option(
        1,
        "L: 1 = inner states fed back as observations (the report); >1 = truncated BPTT over windows of "
        "L steps of each env's stream, from the stored state at each window's and each episode's first step (the blog)",
        low=1,
    )
    reset_state: bool = option(
        True,
        "zero the policy's inner state at every episode's start; false: carry it over from the episode before "
        "(as the reference recurrent PPO's reset_hidden_state: False), in acting and in the states training "
        "starts from",
    )
    seed: int = option(0, "seeds envs, weights, action sampling and minibatch shuffling", low=0)
    logdir: str = option("runs", "parent folder of run folders")
    run_name: str = option("", "run folder name under --logdir ('' = env-alg-policy-sSEED-time)")
    save_every: int = option(1, "checkpoint every N updates (and at the end)", low=1)
    keep_checkpoints: int = option(
        0, "also keep the first checkpoint past every multiple of N env steps in checkpoints/ (0 = off)", low=0
    )
    norm_obs: bool = option(True, "running observation normalisation (its statistics are checkpointed)")
    norm_reward: bool = option(False, "divide rewards by the running std of the discounted return")
    mask_obs: str = option("", "observation indices to zero, e.g. 2,3 hides the cart-pole's velocities")
    drop_obs: str = option(
        "", "parts of a Dict or Tuple observation to leave out, comma-separated by key or path, e.g. mission"
    )
    obs_extras: bool = option(
        False, "also observe the previous action and reward (parts prev_action, prev_reward; 0 at an episode's start)"
    )
    wiring: str = option(
        "",
        "the wiring (ncps's) of an ltc, ltc_synaptic or cfc: full, random, ncp or autoncp ('' = every synapse)",
        choices=("", *WIRINGS),
    )
    wiring_args: dict = option(
        {}, "the wiring's arguments by ncps's names, as JSON, e.g. '{\"output_size\": 1, \"sparsity_level\": 0.5}'"
    )
    reward: str = option("env", "env, or cartpole-report: -2 on failure, else 1 - q*u^2", choices=REWARDS)
    control_penalty: float = option(0.2, "q of the cart-pole-report reward", low=0)
    lr: float | None = option(None, "learning rate", low=0, low_open=True, kind=float)
    gamma: float = option(0.99, "discount factor of the returns", low=0, high=1)
    ent_coef: float = option(0.0, "entropy bonus coefficient", low=0)
    jit: bool = option(
        True,
        "XLA-compile the act step and the update (not the update of dopri + bptt, "
        "nor of a CNN before an mlp, gru, lstm, cfc or lmu)",
    )
    overlap: bool = option(
        False,
        "PPO: update on rollout k while rollout k+1 is collected, on another core, with the weights from before "
        "that update (a policy lag of exactly one update; the ratio, value targets and bootstrap use what the "
        "behaviour policy recorded); a stop drops the rollout not yet trained on, and a resume collects afresh",
    )
    preset: str = option(
        "", "the named settings this run started from (derl_rnn/presets/); '' = none", choices=("", *PRESETS)
    )
    ode: OdeOptions = dataclasses.field(default_factory=OdeOptions, metadata={"help": "ODE cell options"})

    def __post_init__(self) -> None:
        groups = ("*", "ode", self.policy) if self.policy in ode_kinds() else ("*", self.policy)
        defaults = {k: v for group in groups for k, v in self.POLICY_DEFAULTS.get(group, {}).items()}
        for name, value in defaults.items():
            if getattr(self, name) is None:
                object.__setattr__(self, name, value)
        check_fields(self)
        if self.run_name in (".", "..") or any(c in self.run_name for c in "/\\"):
            raise ValueError(f"--run-name must be a plain folder name (no / \\ . ..), got {self.run_name!r}")
        if self.total_steps % self.num_envs:
            lower = self.total_steps // self.num_envs * self.num_envs
            nearest = " or ".join(str(v) for v in (lower, lower + self.num_envs) if v)
            raise ValueError(
                f"--total-steps {self.total_steps} is not a multiple of --num-envs {self.num_envs} (all envs step "
                f"together); use {nearest}"
            )
        if self.seq_len > self.steps_per_env:
            raise ValueError(
                f"--seq-len {self.seq_len} is longer than --steps-per-env {self.steps_per_env}: every sequence would "
                f"be at most {100 * self.steps_per_env // self.seq_len}% real steps; use --seq-len 1 to "
                f"{self.steps_per_env}"
            )
        parse_cores(self.cores)
        if self.overlap and self.alg != "ppo":
            raise ValueError(
                f"--overlap true needs --alg ppo: {self.alg} plays one episode per env from a fresh reset for each "
                "update, so there is no next rollout to collect during one"
            )
        if self.vec_env in ("envpool", "mujoco") and self.env_wrappers:
            raise ValueError(
                f"--vec-env {self.vec_env} steps the env without gymnasium's wrappers; leave out --env-wrappers"
            )
        if not all(isinstance(n, int) and not isinstance(n, bool) and n > 0 for n in self.head_units):
            raise ValueError(f"--head-units must be a JSON list of positive whole numbers, got {self.head_units!r}")
        if self.critic == "none" and self.needs_critic:
            raise ValueError(f"--critic none is not allowed with --alg {self.alg} (it needs a value function)")
        if not isinstance(self.ode, OdeOptions):
            raise ValueError(f"ode must be OdeOptions, got {type(self.ode).__name__}")

    @property
    def vec_backend(self) -> str:
        """The backend the runner's envs step in: ``--vec-env`` with auto resolved."""
        if self.vec_env != "auto":
            return self.vec_env
        batched = self.env in MUJOCO_BATCH_ENVS and self.num_envs >= MUJOCO_BATCH_FROM
        return "mujoco" if batched and not (self.obs_extras or self.env_wrappers) else "serial"

    @property
    def actor_critic(self) -> tuple[str, str]:
        """(actor kind, critic kind) with 'same' resolved ('shared': no network of its own)."""
        return self.policy, self.policy if self.critic == "same" else self.critic

    def unused_settings(self) -> dict[str, str]:
        """Fields this run never reads -> why: the ODE options without an ODE cell (cfc and lmu
        read only ``dt``), dopri's tolerances with a fixed-step solver, the cart-pole-report reward's penalty
        with another reward. The command line refuses them unless they are left at their defaults."""
        kinds = set(self.actor_critic)
        nets = f"--policy {self.policy}" + ("" if self.critic == "same" else f" and --critic {self.critic}")
        unused = {}
        if not kinds & set(ode_kinds()):
            for f in dataclasses.fields(OdeOptions):
                if f.name != "dt" or not kinds & set(dt_kinds()):
                    unused[f.name] = f"it applies to the ODE cells ({', '.join(ode_kinds())}), not to {nets}"
        elif self.ode.solver != "dopri":
            unused.update(dict.fromkeys(("rtol", "atol"), f"it applies to --solver dopri, not {self.ode.solver}"))
        if self.reward != "cartpole-report":
            unused["control_penalty"] = f"it applies to --reward cartpole-report, not {self.reward}"
        if not kinds & set(wired_kinds()):
            unused["wiring"] = unused["wiring_args"] = f"it applies to {listing(wired_kinds())}, not to {nets}"
        elif not self.wiring:
            unused["wiring_args"] = "it applies to a --wiring"
        return unused

    @property
    def wiring_spec(self) -> dict | None:
        """The wired cells' ``wiring`` argument (``cells.wiring.make_wiring``'s), or None."""
        return {"kind": self.wiring, **self.wiring_args} if self.wiring else None

    def to_dict(self) -> dict[str, Any]:
        """What ``config.json`` holds: every field, the algorithm's name and the file's format first."""
        return {"alg": self.alg, "format": CONFIG_FORMAT, **dataclasses.asdict(self)}


@dataclasses.dataclass(frozen=True)
class PPOConfig(TrainConfig):
    """PPO-Clip: the usual continuous-control settings (CleanRL/DERL), 2048 steps per rollout."""

    alg: ClassVar[str] = "ppo"
    # the report's 16 neurons; the ODE cells learn faster at 1e-3 than at 3e-4; the LTC holds what it
    # learns with a GRU critic (experiments/DECISIONS.md, "Which LTC --policy ltc should be"), and at its
    # fused step it holds at 5e-4, not at 1e-3 ("The LTC's solver for speed")
    POLICY_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {
        "*": {"units": 64, "lr": 3e-4, "critic": "same"},
        "ode": {"units": 16, "lr": 1e-3},
        "ltc": {"units": 16, "lr": 5e-4, "critic": "gru"},
    }

    norm_reward: bool = option(True, "divide rewards by the running std of the discounted return")
    adam_eps: float = option(1e-5, "Adam's epsilon", low=0, low_open=True)
    anneal_lr: bool = option(True, "anneal the learning rate linearly to 0")
    gae_lambda: float = option(0.95, "GAE lambda (1 = Monte-Carlo advantages)", low=0, high=1)
    epochs: int = option(10, "passes over each rollout", low=1)
    minibatches: int = option(32, "minibatches of whole sequences per epoch", low=1)
    clip: float = option(0.2, "PPO-Clip range of the probability ratio (and of the value change)", low=0, low_open=True)
    clip_vloss: bool = option(True, "clip the value loss as the surrogate is clipped")
    vf_coef: float = option(0.5, "value-loss coefficient", low=0)
    max_grad_norm: float = option(0.5, "global-norm gradient clipping", low=0, low_open=True)


@dataclasses.dataclass(frozen=True)
class ReinforceConfig(TrainConfig):
    """Masked REINFORCE with the blog's settings: Acrobot, GRU 16, sequences of 10, one episode per
    update, RMSProp 0.01 decayed x0.9 every 1000 updates; a ``--critic`` adds a learned baseline."""

    alg: ClassVar[str] = "reinforce"
    needs_critic: ClassVar[bool] = False
    POLICY_DEFAULTS: ClassVar[dict[str, dict[str, Any]]] = {"*": {"units": 16, "lr": 0.01, "critic": "none"}}

    env: str = env_field("Acrobot-v1")
    policy: str = policy_field("gru")
    num_envs: int = option(1, "envs in the vector env; each plays one episode per update", low=1)
    total_steps: int = option(500_000, "env steps to train for", low=1)
    steps_per_env: int = option(500, "the cap on one episode's length", low=1)
    seq_len: int = option(10, "L: the length of the masked windows each episode is cut into", low=1)
    save_every: int = option(10, "checkpoint every N updates (and at the end)", low=1)
    norm_obs: bool = option(False, "running observation normalisation (its statistics are checkpointed)")
    lr_decay: float = option(0.9, "learning-rate factor every --lr-decay-every updates", low=0)
    lr_decay_every: int = option(1000, "updates between learning-rate decays", low=1)
    gamma: float = option(1.0, "discount factor of the returns", low=0, high=1)
    ent_coef: float = option(0.01, "entropy bonus coefficient", low=0)
    clip_norm: float = option(5.0, "per-tensor gradient clip-by-norm", low=0, low_open=True)
    vf_coef: float = option(0.5, "value-loss coefficient of the learned baseline (with a --critic)", low=0)

    def unused_settings(self) -> dict[str, str]:
        unused = super().unused_settings()
        if self.critic == "none":
            unused["vf_coef"] = "it weighs the learned baseline's loss, and --critic is none"
        return unused


CONFIGS: dict[str, type[TrainConfig]] = {c.alg: c for c in (PPOConfig, ReinforceConfig)}
ALGS = tuple(CONFIGS)


def with_preset(name: str, **overrides: Any) -> TrainConfig:
    """The config of preset ``name`` with ``overrides`` (field values) on top."""
    if name not in PRESETS:
        raise ValueError(f"--preset {name!r} is unknown; choose from {', '.join(PRESETS)}")
    return from_dict({**PRESETS[name], **overrides, "preset": name}, source=f"preset {name!r}")


def vec_env_of_format_3(values: dict[str, Any]) -> dict[str, Any]:
    """A format-3 config's ``envpool``, ``mujoco_batch``, ``asynchronous`` and ``env_workers`` as the
    ``vec_env`` that does what they did (its worker processes, gone, as async: the same numbers)."""
    values = dict(values)
    envpool, batch = values.pop("envpool", False), values.pop("mujoco_batch", "auto")
    asynchronous, workers = values.pop("asynchronous", False), values.pop("env_workers", 0)
    if envpool:
        vec_env = "envpool"
    elif batch == "true":
        vec_env = "mujoco"
    elif asynchronous or workers:
        vec_env = "async"
    else:
        vec_env = "serial" if batch == "false" else "auto"
    return {**values, "vec_env": vec_env}


def from_dict(values: dict[str, Any], source: str = "config") -> TrainConfig:
    """A config from ``to_dict``'s form or from the flat form (ODE options beside the other fields,
    as presets and flat ``config.json`` files hold them); fields it lacks take their defaults, so a
    run folder whose config predates a field still resumes. Format 3 is read through
    ``vec_env_of_format_3``; any other ``format`` than ``CONFIG_FORMAT`` (``run_folder.read_config``
    says 1 for a file without one) is refused."""
    values = dict(values)
    fmt = values.pop("format", CONFIG_FORMAT)
    if fmt == 3:
        values, fmt = vec_env_of_format_3(values), CONFIG_FORMAT
    if fmt != CONFIG_FORMAT:
        raise ValueError(
            f"{source} is config format {fmt!r}; this derl_rnn reads formats 3 and {CONFIG_FORMAT} only "
            "(train the run again, or use the derl_rnn that wrote it)"
        )
    alg = values.pop("alg", "ppo")
    if alg not in CONFIGS:
        raise ValueError(f"{source}: alg {alg!r} is unknown; choose from {', '.join(ALGS)}")
    cls = CONFIGS[alg]
    values.pop("resume", None)  # a command-line flag, not a setting of the run: flat files may hold it
    ode = values.pop("ode", {})
    if not isinstance(ode, (dict, OdeOptions)):
        raise ValueError(f"{source}: ode holds a {type(ode).__name__}, not the ODE options")
    ode = dataclasses.asdict(ode) if isinstance(ode, OdeOptions) else dict(ode)
    for f in dataclasses.fields(OdeOptions):  # the flat form names dt by its flag, cell_dt, or as dt
        for name in (f.name, "cell_dt") if f.name == "dt" else (f.name,):
            if name in values:
                ode[f.name] = values.pop(name)
    unknown = sorted(set(values) - {f.name for f in dataclasses.fields(cls)})
    unknown += sorted(set(ode) - {f.name for f in dataclasses.fields(OdeOptions)})
    if unknown:
        raise ValueError(f"{source}: unknown setting {unknown[0]!r} for --alg {alg}")
    try:
        return cls(**values, ode=OdeOptions(**ode))
    except ValueError as e:
        raise ValueError(f"{source}: {e}") from None
