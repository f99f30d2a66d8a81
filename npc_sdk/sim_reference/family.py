"""Training on a family of scenes: one env per scene, each episode in one drawn at random.

A policy trained on one city learns that city. :class:`SceneFamily` holds a
:class:`~npc_sdk.sim_reference.env.NavEnv` per scene (same options for all) and plays each episode in
one of them, drawn uniformly by its own seeded generator, so that what the policy learns carries to
levels it has not seen. Between resets it is the drawn env: ``step`` and every attribute
(``task``, ``body``, ``walk_graph``, ``trajectory``, ...) are that env's.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from npc_sdk.errors import InputError

__all__ = ["SceneFamily"]


class SceneFamily:
    """Episodes drawn over several envs (a ``reset``/``step`` env like the ones it holds).

    Args:
        envs: the envs, one per scene; their observation and action spaces must agree.
        first_share: the share of episodes played in the first env (the main scene), the others
            sharing the rest evenly; None: every env alike.

    ``reset(seed=S)`` seeds the family's generator with ``S``; every reset then draws the env and a
    seed for that env's task from it, so the same seed gives the same episodes.
    """

    def __init__(self, envs: Sequence[Any], first_share: float | None = None) -> None:
        if not envs:
            raise InputError("a scene family needs at least one env")
        if first_share is not None and not (0.0 < first_share < 1.0 and len(envs) > 1):
            raise InputError(
                f"scene family first_share {first_share!r}: expected a share in (0, 1) of 2+ envs"
            )
        self.weights = (
            None
            if first_share is None
            else np.array([first_share] + [(1.0 - first_share) / (len(envs) - 1)] * (len(envs) - 1))
        )
        first = envs[0]
        for e in envs[1:]:
            if e.observation_space != first.observation_space or e.action_space != first.action_space:
                raise InputError(
                    f"scene family: {e.scene.name}'s observation or action space differs from "
                    f"{first.scene.name}'s"
                )
        self.envs = list(envs)
        self.current = first
        self.observation_space = first.observation_space
        self.action_space = first.action_space
        self._rng: np.random.Generator | None = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        if self.weights is None:
            k = int(self._rng.integers(len(self.envs)))
        else:
            k = int(self._rng.choice(len(self.envs), p=self.weights))
        self.current = self.envs[k]
        return self.current.reset(seed=int(self._rng.integers(2**63)), options=options)

    def step(self, action):
        return self.current.step(action)

    def __getattr__(self, name: str) -> Any:
        if name in ("envs", "current", "weights"):  # not set yet (during unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.current, name)
