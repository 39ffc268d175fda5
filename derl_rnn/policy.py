"""Actor-critic around any Keras RNN cell (or an MLP), with one flat inner-state vector.

The observation (any space of ``spaces``) is first encoded into one feature vector
(``ObsEncoder``, shared by actor and critic), which the actor's and the critic's recurrent cores
(``RecurrentCore``) read, each with its head (after the ReLU layers of ``--head-units``, if any);
a ``shared`` critic is a value head on the actor's core. The policy's inner state is the actor's
state concatenated with the critic's, flattened to shape (batch, state_size): that vector is what
the runner stores as an extra observation at every env step and what a training sequence starts
from.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import gymnasium as gym
import keras
import numpy as np
import tensorflow as tf
import tensorflow_probability as tfp

from derl_rnn.cells.make import make_cell
from derl_rnn.cells.registry import ode_kinds, wired_kinds
from derl_rnn.cells.wiring import check_arguments
from derl_rnn.config import OdeOptions, TrainConfig
from derl_rnn.data.spaces import ObsPart, action_size, obs_parts
from derl_rnn.nets.distributions import ActionDistribution
from derl_rnn.nets.obs_encoder import ObsEncoder

tfd = tfp.distributions


class RecurrentCore(keras.layers.Layer):
    """The actor's or the critic's core, between the observation's features and its head: a recurrent
    cell, one time step at a time (``advance``) or over a sequence (``unroll``), or an MLP, whose
    state is empty."""

    def __init__(self, kind: str, units: int, ode: OdeOptions | None = None, wiring: dict | None = None, **kwargs):
        super().__init__(**kwargs)
        self.kind = kind
        if kind == "mlp":
            self.hidden = [keras.layers.Dense(units, activation="tanh", name=f"{self.name}_dense{i}") for i in range(2)]
            self.sizes: list[int] = []
        else:
            options = dataclasses.asdict(ode or OdeOptions())
            self.cell = make_cell(kind, units, name=f"{self.name}_cell", wiring=wiring, **options)
            size = self.cell.state_size
            self.sizes = [size] if isinstance(size, int) else list(size)

    @property
    def state_size(self) -> int:
        return sum(self.sizes)

    def _split(self, state: tf.Tensor) -> list[tf.Tensor]:
        return tf.split(state, self.sizes, axis=-1) if len(self.sizes) > 1 else [state]

    def mlp(self, x: tf.Tensor) -> tf.Tensor:
        for layer in self.hidden:
            x = layer(x)
        return x

    def step(self, obs: tf.Tensor, states: list[tf.Tensor]) -> tuple[tf.Tensor, list[tf.Tensor]]:
        """One time step of the cell on its state's parts: (B, D), [(B, S_i)] -> (B, H), [(B, S_i)]."""
        out, new = self.cell(obs, states)
        return out, list(new) if isinstance(new, (list, tuple)) else [new]

    def advance(self, obs: tf.Tensor, state: tf.Tensor) -> tuple[tf.Tensor, tf.Tensor]:
        """One time step: (B, D), (B, S) -> features (B, H), next state (B, S)."""
        if self.kind == "mlp":
            return self.mlp(obs), state
        out, new = self.step(obs, self._split(state))
        return out, tf.concat(new, axis=-1)


def unroll(cores: list[RecurrentCore], obs: tf.Tensor, states: list[tf.Tensor], restart: tf.Tensor) -> list[tf.Tensor]:
    """Cores over the same features (B, L, D) -> each core's features (B, L, H_i); the recurrent
    ones in one loop over time, each taking its stored state (B, L, S_i) where ``restart`` (B, L)
    is 1 (a window's first step and each episode's first) and carrying its own elsewhere.

    At a PPO minibatch's small batches an iteration's fixed costs are most of its time, so the
    cores share one loop, the state stays split into its parts inside it, and the cells' weights
    are read once before it: a variable read inside the loop is a new tensor at every iteration,
    which the gradient keeps and copies at every iteration."""
    length = obs.shape[1]
    loop = [i for i, core in enumerate(cores) if core.kind != "mlp"]
    feats = [core.mlp(obs) if core.kind == "mlp" else None for core in cores]
    if length == 1:  # the report's L = 1: one time step, no loop
        for i in loop:
            feats[i] = cores[i].advance(obs[:, 0], states[i][:, 0])[0][:, None]
        return feats
    time_major = lambda x: tf.transpose(x, [1, 0, *range(2, len(x.shape))])  # noqa: E731
    xs, restart = time_major(obs), time_major(restart[..., None] > 0)
    stored = [[time_major(p) for p in cores[i]._split(states[i])] for i in loop]

    def body(t, parts, outs):
        for n, i in enumerate(loop):
            here = [tf.where(restart[t], s[t], p) for s, p in zip(stored[n], parts[n])]
            out, parts[n] = cores[i].step(xs[t], here)
            outs[n] = outs[n].write(t, out)
        return t + 1, parts, outs

    start = (0, [[s[0] for s in parts] for parts in stored], [tf.TensorArray(obs.dtype, length) for _ in loop])
    weights = [w for i in loop for w in cores[i].cell.weights]
    with keras.StatelessScope(state_mapping=[(w, tf.identity(w.value)) for w in weights]):
        _, _, outs = tf.while_loop(lambda t, *_: t < length, body, start, maximum_iterations=length)
    for i, ta in zip(loop, outs):
        feats[i] = tf.transpose(ta.stack(), [1, 0, 2])
    return feats


def _check_wiring(units: int, wiring: dict) -> None:
    """A ValueError naming the flags where ``--wiring-args`` hold an argument the wiring does not take."""
    try:
        check_arguments(units, **wiring)
    except TypeError as e:
        args = {k: v for k, v in wiring.items() if k != "kind"}
        raise ValueError(f"--wiring-args {args} do not fit --wiring {wiring['kind']}: {e}") from None


class ActorCritic(keras.Model):
    """pi(a | o, h) and V(o, h); the critic may be another kind of network, a head on the actor's core, or none."""

    def __init__(
        self,
        parts: ObsPart | dict[str, ObsPart],
        action_space: gym.Space,
        actor: str,
        critic: str,
        units: int,
        ode: OdeOptions | None = None,
        wiring: dict | None = None,
        head_units: Sequence[int] = (),
        **kwargs,
    ):
        super().__init__(**{"name": "policy", **kwargs})  # a fixed name: checkpoints key on variable paths
        self.action = ActionDistribution(action_space)
        out_dim = action_size(action_space)
        self._parts = tuple(parts.items()) if isinstance(parts, dict) else parts  # untracked by Keras
        self.obs_encoder = ObsEncoder(parts, name="obs_encoder")
        if wiring is not None:
            _check_wiring(units, wiring)
        wired = lambda kind: wiring if kind in wired_kinds() else None  # noqa: E731 - the nets a wiring applies to
        self.actor = RecurrentCore(actor, units, ode, wired(actor), name="actor")
        # the layers between a core and each head (``--head-units``): a readout that is not linear in
        # the core's state, so that a memory cell need not compute the action's conjunctions itself
        body = lambda head: [  # noqa: E731
            keras.layers.Dense(n, activation="relu", name=f"{head}_body{i}") for i, n in enumerate(head_units)
        ]
        self.pi_body = body("pi")
        self.pi_head = keras.layers.Dense(
            out_dim, kernel_initializer=keras.initializers.Orthogonal(0.01), name="pi_head"
        )
        self.has_critic = critic != "none"
        own_core = self.has_critic and critic != "shared"
        self.critic = RecurrentCore(critic, units, ode, wired(critic), name="critic") if own_core else None
        self.v_body = body("v") if self.has_critic else []
        self.v_head = keras.layers.Dense(1, name="v_head") if self.has_critic else None
        if self.action.kind == "box":
            self.log_std = self.add_weight(shape=(out_dim,), initializer="zeros", name="log_std")
        self.state_size = self.actor.state_size + (self.critic.state_size if self.critic else 0)
        self._split_at = [self.actor.state_size, self.state_size - self.actor.state_size]
        # build every weight now, so optimizers and checkpoints see them all
        zeros = tf.nest.map_structure(lambda s: tf.zeros(s.shape, s.dtype), self.obs_spec(1))
        self.step(zeros, tf.zeros((1, self.state_size)))

    @property
    def parts(self) -> ObsPart | dict[str, ObsPart]:
        """The observation's parts (``spaces.obs_parts``): a plain dict, which Keras would wrap if stored."""
        return dict(self._parts) if isinstance(self._parts, tuple) else self._parts

    @property
    def discrete(self) -> bool:
        """Whether the action is one integer (a Discrete space)."""
        return self.action.kind == "discrete"

    @property
    def obs_dim(self) -> int:
        """Entries of a 1-d Box observation, which the analysis tools index (portraits, probes)."""
        if isinstance(self.parts, dict) or len(self.parts.shape) != 1:
            raise ValueError(f"this tool takes a policy that observes a 1-d Box, not {self.parts}")
        return self.parts.shape[0]

    def obs_spec(self, *lead: int | None) -> tf.TensorSpec | dict[str, tf.TensorSpec]:
        """The observations' specs, with leading dimensions ``lead`` (a batch, or a batch and a time)."""
        return tf.nest.map_structure(lambda p: tf.TensorSpec((*lead, *p.shape), tf.as_dtype(p.dtype)), self.parts)

    @property
    def xla_differentiable(self) -> bool:
        """False where XLA cannot build the backward pass (dopri + bptt: no iteration bound)."""
        cells = [e.cell for e in (self.actor, self.critic) if e is not None and e.kind != "mlp"]
        return all(getattr(getattr(c, "options", None), "xla_differentiable", True) for c in cells)

    @property
    def xla_update(self) -> bool:
        """Whether XLA should compile the update: where it can, but not for a CNN in front of a
        cell without a solver, since XLA's CPU backend runs the convolutions' gradients several
        times slower than TensorFlow's own kernels; an ODE cell's unrolled sub-steps gain more
        from XLA than that costs."""
        kinds = {e.kind for e in (self.actor, self.critic) if e is not None}
        return self.xla_differentiable and (not self.obs_encoder.cnns or bool(kinds & set(ode_kinds())))

    def initial_state(self, batch: int) -> np.ndarray:
        return np.zeros((batch, self.state_size), np.float32)

    def dist(self, params: tf.Tensor) -> tfd.Distribution:
        return self.action.dist(params, getattr(self, "log_std", None))

    def mode(self, params: tf.Tensor) -> tf.Tensor:
        """The deterministic action: the mean, or the most likely choice of each discrete component."""
        return self.action.mode(params)

    def actor_step(self, obs, state: tf.Tensor) -> tuple[tf.Tensor, tf.Tensor]:
        """``step`` without the critic, observations (B, ...) and the actor's state (B, actor.state_size)
        -> (distribution params, next actor state): acting needs no critic."""
        feat, state = self.actor.advance(self.obs_encoder(obs), state)
        return self.policy_params(feat), state

    def policy_params(self, feat: tf.Tensor) -> tf.Tensor:
        """The action distribution's parameters from the actor core's features, (B, ...) or (B, L, ...)."""
        for layer in self.pi_body:
            feat = layer(feat)
        return self.pi_head(feat)

    def value_of(self, feat: tf.Tensor) -> tf.Tensor:
        """The value from the features of the critic's core (or the actor's, ``shared``), without the last axis."""
        for layer in self.v_body:
            feat = layer(feat)
        return self.v_head(feat)[..., 0]

    def step(self, obs, state: tf.Tensor) -> tuple[tf.Tensor, tf.Tensor, tf.Tensor]:
        """One time step for a batch of observations (B, ...) and inner states (B, S) -> (distribution
        params, value, next state)."""
        sa, sc = tf.split(state, self._split_at, axis=-1)
        x = self.obs_encoder(obs)
        feat, sa = self.actor.advance(x, sa)
        params = self.policy_params(feat)
        if not self.has_critic:
            return params, tf.zeros(tf.shape(x)[:1]), sa
        if not self.critic:  # shared: the value reads the actor's features
            return params, self.value_of(feat), sa
        vfeat, sc = self.critic.advance(x, sc)
        return params, self.value_of(vfeat), tf.concat([sa, sc], -1)

    def forward_sequences(self, obs, state: tf.Tensor, restart: tf.Tensor) -> tuple[tf.Tensor, tf.Tensor]:
        """Training pass over sequences (B, L, ...) with the inner state stored at each step (B, L, S),
        taken where ``restart`` (B, L) is 1 -> (params, values)."""
        sa, sc = tf.split(state, self._split_at, axis=-1)
        x = self.obs_encoder(obs)
        cores = [self.actor, self.critic] if self.critic else [self.actor]
        feats = unroll(cores, x, [sa, sc][: len(cores)], restart)
        params = self.policy_params(feats[0])
        if not self.has_critic:
            return params, tf.zeros(tf.shape(x)[:2])
        return params, self.value_of(feats[-1])  # a shared critic reads the actor's features

    def make_act(
        self, generator: tf.random.Generator, deterministic: bool = False, jit: bool = True
    ) -> tf.types.experimental.ConcreteFunction:
        """The act step: ``step`` and the choice of the action, compiled: (obs, state) -> action, log-prob, value, next
        state, one call per vector step.

        With ``jit`` the network and the choice of the action are two XLA programs: XLA compiles
        the sampling inside the network's program into one several times slower than the two, and
        the actions and log-probs are the same bits either way (``tests/test_runner.py``)."""
        spec = [self.obs_spec(None), tf.TensorSpec((None, self.state_size), tf.float32)]
        # plain Python branching only: no AutoGraph, whose re-parsing warns once per later policy
        forward = tf.function(self.step, jit_compile=jit, autograph=False)

        @tf.function(jit_compile=jit, autograph=False)
        def choose(params):
            d = self.dist(params)
            if deterministic:
                action = self.mode(params)
            else:
                action = d.sample(seed=tf.cast(generator.make_seeds(1)[:, 0], tf.int32))
            return action, d.log_prob(action)

        @tf.function(input_signature=spec, autograph=False)
        def act(obs, state):
            params, value, next_state = forward(obs, state)
            return (*choose(params), value, next_state)

        return act.get_concrete_function()  # calling it skips tf.function's dispatch: ~2x less overhead

    def make_value(self) -> tf.types.experimental.ConcreteFunction:
        spec = [self.obs_spec(None), tf.TensorSpec((None, self.state_size), tf.float32)]
        return tf.function(
            lambda obs, state: self.step(obs, state)[1], input_signature=spec, autograph=False
        ).get_concrete_function()


def build_policy(cfg: TrainConfig, observation_space: gym.Space, action_space: gym.Space) -> ActorCritic:
    """The policy a config describes (``cfg.policy``, ``cfg.critic``, ``cfg.units``, ``cfg.ode``, its
    wiring) for the spaces of an env that ``envs.make_env`` made."""
    actor, critic = cfg.actor_critic
    parts = obs_parts(observation_space)
    return ActorCritic(parts, action_space, actor, critic, cfg.units, cfg.ode, cfg.wiring_spec, cfg.head_units)
