"""Small configs, runners and checks shared by the tests."""

import numpy as np

from derl_rnn.cli import parse_config
from derl_rnn.config import TrainConfig
from derl_rnn.trainer import Trainer


def config(*flags: str) -> TrainConfig:
    return parse_config(list(flags))[0]


def trainer(*flags: str, run_dir: str = "/nonexistent") -> Trainer:
    return Trainer(config(*flags), run_dir)


def directional_derivatives(loss_and_grads, cell, seq, x0, eps: float = 1e-6) -> tuple[float, float]:
    """(analytic, central-difference) derivative of the loss along one random direction in
    (inputs, initial state, every trainable weight); ``loss_and_grads(cell, seq, x0)`` returns
    (loss, gradients of seq, x0 and the cell's trainable variables, in that order)."""
    _, grads = loss_and_grads(cell, seq, x0)
    assert all(g is not None for g in grads)
    rng = np.random.default_rng(2)
    dirs = [rng.normal(size=g.shape) for g in grads]
    analytic = sum(float(np.sum(g.numpy() * d)) for g, d in zip(grads, dirs))
    originals = [v.numpy() for v in cell.trainable_variables]

    def shifted(sign):
        for v, w, d in zip(cell.trainable_variables, originals, dirs[2:]):
            v.assign(w + sign * eps * d)
        return float(loss_and_grads(cell, seq + sign * eps * dirs[0], x0 + sign * eps * dirs[1])[0])

    numeric = (shifted(1) - shifted(-1)) / (2 * eps)
    for v, w in zip(cell.trainable_variables, originals):
        v.assign(w)
    return analytic, numeric
