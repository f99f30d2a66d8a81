"""The informed reward of the paper's Eq. 2, as ``spec/reward.md`` states it.

One implementation serves the reference simulation (training) and the runtime (the ``r_t`` it feeds
back into the observation on a host).
"""

from __future__ import annotations

import math

from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import DEFAULT_ALPHA, GOAL_HEIGHT, GOAL_RADIUS, GOAL_REWARD

__all__ = ["ProgressReward", "touches_goal"]


class ProgressReward:
    """Eq. 2: ``R_t = max(min_{i<t} D_i - D_t, 0) - alpha + GOAL_REWARD * T_g``.

    Args:
        alpha: the per-decision penalty (``DEFAULT_ALPHA``).
    """

    def __init__(self, alpha: float = DEFAULT_ALPHA) -> None:
        if not (math.isfinite(alpha) and alpha >= 0.0):
            raise InputError(f"alpha is {alpha}, expected a finite number >= 0")
        self.alpha = float(alpha)
        self.best = math.inf

    def reset(self, distance: float) -> None:
        """Start an episode at goal distance ``D_0`` (m)."""
        self.best = _distance(distance)

    def step(self, distance: float, touched_goal: bool) -> float:
        """The reward of a decision that ended at goal distance ``D_t`` (m)."""
        d = _distance(distance)
        if self.best == math.inf:
            raise InputError("ProgressReward.step before reset: call reset(D_0) at episode start")
        progress = max(self.best - d, 0.0)
        self.best = min(self.best, d)
        return progress - self.alpha + (GOAL_REWARD if touched_goal else 0.0)


def _distance(d: float) -> float:
    if not (math.isfinite(d) and d >= 0.0):
        raise InputError(f"goal distance is {d}, expected a finite number of metres >= 0")
    return float(d)


def touches_goal(
    agent: tuple[float, float, float],
    goal: tuple[float, float, float],
    agent_radius: float,
    agent_height: float,
) -> bool:
    """Whether the agent's cylinder (feet at ``agent``) overlaps the goal cylinder (base at ``goal``)."""
    ax, ay, az = agent
    gx, gy, gz = goal
    if math.hypot(ax - gx, ay - gy) > GOAL_RADIUS + agent_radius:
        return False
    return az <= gz + GOAL_HEIGHT and gz <= az + agent_height
