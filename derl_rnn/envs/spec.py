"""``EnvSpec``: which env a run trains on, how it is wrapped, and where its copies step.

It is made once from the run's config and passed whole to whatever makes envs: the trainer,
the backends, evaluation, the analysis tools and the export. Making it checks what the config
cannot check without the envs: that the user's wrappers can be imported.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

from derl_rnn.envs.user_wrappers import Wrappers, check_wrappers, parse_wrappers

if TYPE_CHECKING:
    from derl_rnn.config import TrainConfig


@dataclasses.dataclass(frozen=True)
class EnvSpec:
    """One env as a run trains on it: the gymnasium id and its keyword arguments, the user's
    wrappers around it (``--env-wrappers``, as (module:Class, kwargs) pairs), the observation
    entries hidden (``mask_obs``) or parts left out (``drop_obs``), the training reward; and
    the backend the runner's copies step in (``vec_env``, ``auto`` resolved: ``envs.vec_env``)."""

    id: str
    kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    wrappers: Wrappers = ()
    mask_obs: tuple[int, ...] = ()
    drop_obs: tuple[str, ...] = ()
    reward: str = "env"
    control_penalty: float = 0.2
    obs_extras: bool = False  # also observe the previous action and reward
    vec_env: str = "serial"

    @classmethod
    def of(cls, cfg: TrainConfig) -> EnvSpec:
        """The env ``cfg`` trains on; a ValueError (one line) where its wrappers cannot be imported."""
        check_wrappers(cfg.env_wrappers)
        return cls(
            cfg.env,
            dict(cfg.env_kwargs),
            parse_wrappers(cfg.env_wrappers),
            tuple(parse_mask(cfg.mask_obs)),
            tuple(k.strip() for k in cfg.drop_obs.split(",") if k.strip()),
            cfg.reward,
            cfg.control_penalty,
            cfg.obs_extras,
            cfg.vec_backend,
        )


def parse_mask(mask: str) -> list[int]:
    """'1,3' -> [1, 3]; '' -> []."""
    try:
        return [int(i) for i in mask.split(",") if i.strip()]
    except ValueError:
        raise ValueError(f"--mask-obs {mask!r} is not a comma-separated list of integers") from None
