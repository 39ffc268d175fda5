"""ODE solvers and gradients shared by the continuous-time cells.

A cell's state obeys dx/dt = f(x, u, params) over one environment step of length
``dt``, where u is the input's drive (e.g. W_in I + b), held fixed over the step
and computed once per env step by the cell, outside the solver (one matmul per
env step instead of one per solver stage). This module integrates f over the step:

- ``euler`` / ``rk4``: ``unfolds`` fixed sub-steps of size dt/unfolds;
- ``semi_implicit``: the fused LTC step x <- (x + h f A) / (1 + h (1/tau + f))
  (Hasani et al.), which only exists for the LTC, so the cell supplies it;
- ``dopri``: adaptive Dormand-Prince from tensorflow-probability (rtol, atol),
  ``unfolds`` only sets its first step size dt/unfolds.

Gradients (``grad``):

- ``bptt``: plain autodiff through the solver steps (exact gradient of the
  discretised map, memory grows with the number of steps);
- ``adjoint``: adjoint sensitivity, memory independent of the number of steps.
  For euler/rk4 it is the hand-written ``_adjoint_solve`` below: it integrates
  the augmented system (x, a, dL/du, dL/dparams) backwards over the step with the
  same stepper, starting from the stored state at the end of the env step (each
  env step is its own checkpoint), one sub-step at a time (see ``_run``). For
  dopri it is TFP's own adjoint.

A cell takes these as its own constructor arguments (``OdeCell``); ``Integration`` holds them
with ``solver="auto"`` and a missing ``unfolds`` resolved to what the cell integrates with.

The weights go in as explicit tensors (``params``), never captured by closure:
inside ``keras.layers.RNN`` under ``tf.function`` a custom gradient that closes
over variables fails to build its backward pass ("... in list of internal_captures
but not in internal_capture_to_output").
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
from collections.abc import Callable, Sequence
from typing import Any

import keras
import tensorflow as tf
import tensorflow_probability as tfp
from keras import ops

from derl_rnn.cells.registry import DEFAULT_UNFOLDS, GRADS, SOLVERS

Params = Sequence[tf.Tensor]
# f(x, u, params) -> dx/dt; must use only its arguments (no captured weights).
Dynamics = Callable[[tf.Tensor, tf.Tensor, Params], tf.Tensor]
# step(x, u, params, h) -> x after one sub-step of size h.
Step = Callable[[tf.Tensor, tf.Tensor, Params, float], tf.Tensor]
_Deriv = Callable[[list], list]


def softplus_inverse(y: tf.Tensor) -> tf.Tensor:
    """The raw value whose softplus is ``y`` > 0: log(exp(y) - 1) without overflow."""
    return y + tf.math.log(-tf.math.expm1(-y))


def _positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class Integration:
    """How a cell integrates over one env step: a solver of ``SOLVERS`` but auto, its sub-steps, the
    gradient, dopri's tolerances and the step's length ``dt`` in the cell's time."""

    solver: str
    unfolds: int
    grad: str
    rtol: float
    atol: float
    dt: float

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS[1:]:
            raise ValueError(f"solver {self.solver!r} is unknown; choose from {', '.join(SOLVERS)}")
        if self.grad not in GRADS:
            raise ValueError(f"grad {self.grad!r} is unknown; choose from {', '.join(GRADS)}")
        unfolds = self.unfolds
        if isinstance(unfolds, bool) or not isinstance(unfolds, numbers.Integral) or unfolds < 1:
            raise ValueError(f"unfolds must be an int >= 1, got {unfolds!r}")
        if self.solver == "semi_implicit" and self.grad == "adjoint":
            raise ValueError(
                "grad 'adjoint' needs solver euler, rk4 or dopri; 'semi_implicit' is not the "
                "flow of an ODE, so it has no continuous adjoint"
            )
        object.__setattr__(self, "unfolds", int(unfolds))  # numpy scalars -> plain, JSON-able numbers
        for name in ("rtol", "atol", "dt"):
            object.__setattr__(self, name, _positive(name, getattr(self, name)))

    @property
    def xla_differentiable(self) -> bool:
        """Whether jit_compile=True can build the backward pass: not for dopri+bptt,
        whose TFP loop has no iteration bound for XLA to size its stacks by."""
        return not (self.solver == "dopri" and self.grad == "bptt")


def resolve(
    solver: str = "auto",
    unfolds: int | None = None,
    grad: str = "bptt",
    rtol: float = 1e-3,
    atol: float = 1e-3,
    dt: float = 1.0,
    auto: tuple[str, int] = ("rk4", DEFAULT_UNFOLDS),
) -> Integration:
    """The options with ``solver="auto"`` and ``unfolds=None`` resolved: ``auto``, the cell's
    (solver, unfolds), with bptt; rk4 x ``DEFAULT_UNFOLDS`` with the adjoint."""
    default = DEFAULT_UNFOLDS
    if solver == "auto":
        solver, default = ("rk4", DEFAULT_UNFOLDS) if grad == "adjoint" else auto
    return Integration(solver, default if unfolds is None else unfolds, grad, rtol, atol, dt)


def _axpy(s: list, h: float, k: list) -> list:
    return [si + h * ki for si, ki in zip(s, k)]


def _euler(deriv: _Deriv, s: list, h: float) -> list:
    return _axpy(s, h, deriv(s))


def _rk4(deriv: _Deriv, s: list, h: float) -> list:
    k1 = deriv(s)
    k2 = deriv(_axpy(s, h / 2, k1))
    k3 = deriv(_axpy(s, h / 2, k2))
    k4 = deriv(_axpy(s, h, k3))
    return [si + (h / 6) * (a + d) + (h / 3) * (b + c) for si, a, b, c, d in zip(s, k1, k2, k3, k4)]


_STEPPERS = {"euler": _euler, "rk4": _rk4}


def _run(stepper: Callable, deriv: _Deriv, s: list, h: float, steps: int, in_step: bool = False) -> list:
    """``steps`` steps of ``stepper``; ``in_step`` finishes every component before the next step.

    ``steps`` is small and static: a Python loop unrolls into one graph, which is
    faster than tf.while_loop for a handful of steps and XLA-friendly. In the
    adjoint's augmented system nothing feeds the parameter gradients back into
    (x, a), so a graph executor races ahead along (x, a) and holds every step's
    stage terms for the gradient sums: O(steps) memory. ``in_step`` forbids that.
    """
    for _ in range(steps):
        s = stepper(deriv, s, h)
        if in_step:
            with tf.control_dependencies(s):
                s = [tf.identity(t) for t in s]
    return s


def _adjoint_solve(
    f: Dynamics, stepper: Callable, x0: tf.Tensor, u: tf.Tensor, params: Params, h: float, steps: int
) -> tf.Tensor:
    """Fixed-step solve whose gradient comes from the backward augmented ODE."""

    @tf.custom_gradient
    def solve(x0, u, *params):
        x1 = _run(stepper, lambda s: [f(s[0], u, params)], [x0], h, steps)[0]

        def grad_fn(dx1):
            # Fresh copies: in a graph the backward pass lives in its own FuncGraph,
            # where the forward tensors are captures; a tape watching the
            # originals would see no path from them and return zeros.
            wrt = [tf.identity(w) for w in (u, *params)]

            def augmented(s):
                x, a = s[0], s[1]
                with tf.GradientTape() as tape:
                    tape.watch([x, *wrt])
                    dx = f(x, wrt[0], wrt[1:])
                vjps = tape.gradient(
                    dx, [x, *wrt], output_gradients=a, unconnected_gradients=tf.UnconnectedGradients.ZERO
                )
                return [dx] + [-g for g in vjps]

            start = [x1, dx1] + [tf.zeros_like(w) for w in wrt]
            return _run(stepper, augmented, start, -h, steps, in_step=True)[1:]

        return x1, grad_fn

    return solve(x0, u, *params)


def _dopri_solve(f: Dynamics, x0: tf.Tensor, u: tf.Tensor, params: Params, options: Integration) -> tf.Tensor:
    solver = tfp.math.ode.DormandPrince(
        rtol=options.rtol, atol=options.atol, first_step_size=options.dt / options.unfolds
    )
    t0 = tf.constant(0.0, x0.dtype)
    times = tf.constant([options.dt], x0.dtype)

    def ode_fn(t, x, u, params):
        return f(x, u, params)

    if options.grad == "adjoint":
        results = solver.solve(ode_fn, t0, x0, solution_times=times, constants={"u": u, "params": tuple(params)})
    else:
        # TFP has no public solve without its adjoint: ``Solver.solve`` wraps the private
        # ``_solve`` (the same adaptive loop) in that custom gradient, and bptt needs autodiff
        # through the accepted and rejected Runge-Kutta steps. tests/test_cells.py
        # (test_tfp_private_solve_is_solve_without_its_adjoint) pins what this relies on.
        results = solver._solve(
            ode_fn=functools.partial(ode_fn, u=u, params=tuple(params)),
            initial_time=t0,
            initial_state=x0,
            solution_times=times,
        )
    return results.states[-1]


def integrate(
    f: Dynamics,
    x0: tf.Tensor,
    u: tf.Tensor,
    params: Params,
    options: Integration,
    semi_implicit_step: Step | None = None,
) -> tf.Tensor:
    """State after one env step of length ``options.dt``, starting from ``x0``."""
    params = tuple(params)
    h = options.dt / options.unfolds
    if options.solver == "dopri":
        return _dopri_solve(f, x0, u, params, options)
    if options.solver == "semi_implicit":
        if semi_implicit_step is None:
            raise ValueError("solver 'semi_implicit' is only defined for the LTC cell")
        x = x0
        for _ in range(options.unfolds):
            x = semi_implicit_step(x, u, params, h)
        return x
    stepper = _STEPPERS[options.solver]
    if options.grad == "adjoint":
        return _adjoint_solve(f, stepper, x0, u, params, h, options.unfolds)
    return _run(stepper, lambda s: [f(s[0], u, params)], [x0], h, options.unfolds)[0]


class OdeCell(keras.layers.Layer):
    """Base of the continuous-time cells: state x, output x, x(t+dt) = solve(dx/dt = f).

    It owns the synapse weights every family shares: the drive u = W_in I + b,
    computed once per env step (``drive``), and W_rec, with the shared
    pre-activation u + W_rec x (``synapse``). Subclasses add weights in ``build``,
    extend ``flow_params`` (the tensors ``dynamics`` receives, in order, computed
    from the weights outside the solver so their transforms run once per env
    step) and define ``dynamics``; only the LTC defines ``semi_implicit_step``.
    ``start_state`` lets a non-recurrent cell (Neural ODE) start each env step
    from its input instead of the carried state.
    """

    semi_implicit_step: Step | None = None
    # what --solver auto and --unfolds left out mean for this cell (with --grad bptt; adjoint: rk4 x 6)
    auto_solver, auto_unfolds = "rk4", DEFAULT_UNFOLDS

    def __init__(
        self,
        units: int,
        solver: str = "auto",
        unfolds: int | None = None,
        grad: str = "bptt",
        rtol: float = 1e-3,
        atol: float = 1e-3,
        dt: float = 1.0,
        **kwargs: Any,
    ) -> None:
        """``solver``: one of ``SOLVERS`` (auto: the cell's ``auto_solver``); ``unfolds``: its sub-steps
        per env step (None: the cell's ``auto_unfolds`` with auto, else ``DEFAULT_UNFOLDS``; dopri:
        its first step dt/unfolds); ``grad``: bptt or adjoint; ``rtol``, ``atol``: dopri's tolerances;
        ``dt``: the length of one env step in the cell's time. ``kwargs`` go to Keras."""
        self.options = resolve(solver, unfolds, grad, rtol, atol, dt, auto=(self.auto_solver, self.auto_unfolds))
        super().__init__(**kwargs)
        if isinstance(units, bool) or not isinstance(units, numbers.Integral) or units < 1:
            raise ValueError(f"units must be an int >= 1, got {units!r}")
        if self.options.solver == "semi_implicit" and self.semi_implicit_step is None:
            raise ValueError(f"solver 'semi_implicit' is only defined for the LTC cell, not {type(self).__name__}")
        self.units = self.state_size = self.output_size = int(units)

    def build(self, input_shape) -> None:
        self.w_in = self.add_weight(shape=(input_shape[-1], self.units), initializer="glorot_uniform", name="w_in")
        self.w_rec = self.add_weight(shape=(self.units, self.units), initializer="orthogonal", name="w_rec")
        self.bias = self.add_weight(shape=(self.units,), initializer="zeros", name="bias")

    def drive(self, inputs: tf.Tensor) -> tf.Tensor:
        """u = W_in I + b: the input's part of the pre-activation, fixed over an env step."""
        return tf.matmul(inputs, self.w_in) + self.bias

    def flow_params(self) -> list:
        return [tf.convert_to_tensor(self.w_rec)]  # a tensor, not the variable (see module doc)

    @staticmethod
    def synapse(x: tf.Tensor, u: tf.Tensor, w_rec: tf.Tensor) -> tf.Tensor:
        """The shared pre-activation W_in I + W_rec x + b, with u = W_in I + b."""
        return u + tf.matmul(x, w_rec)

    def dynamics(self, x: tf.Tensor, u: tf.Tensor, params: Params) -> tf.Tensor:
        raise NotImplementedError

    def start_state(self, inputs: tf.Tensor, state: tf.Tensor) -> tf.Tensor:
        """Where the integration over this env step starts: the carried state."""
        return state

    def call(self, inputs, states):
        state = states[0] if isinstance(states, (list, tuple)) else states
        x = integrate(
            self.dynamics,
            self.start_state(inputs, state),
            self.drive(inputs),
            self.flow_params(),
            self.options,
            self.semi_implicit_step,
        )
        return x, [x]

    def get_initial_state(self, batch_size: int) -> list:
        return [ops.zeros((batch_size, self.units), dtype=self.compute_dtype)]

    def get_config(self) -> dict:
        return {**super().get_config(), "units": self.units, **dataclasses.asdict(self.options)}
