"""The curriculum of section III-F: easy goals until 50 % success, then hard goals until 90 % or the budget.

The main process owns one :class:`Curriculum`; workers read its stage through a shared value and report
each episode's outcome back. Its state is plain data, saved in checkpoints.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

from npc_sdk.train.config import CurriculumConfig

__all__ = ["STAGES", "Curriculum"]

STAGES = ("easy", "hard", "done")


@dataclass
class Curriculum:
    config: CurriculumConfig
    stage: str = "easy"
    episodes: int = 0
    """Episodes finished in the whole run."""
    stage_started: dict[str, int] = field(default_factory=lambda: {"easy": 0})
    """Episode count at which each stage began."""
    recent: deque = field(default_factory=deque)
    """Successes (0/1) of the last ``window`` episodes of the current stage."""

    @property
    def success_rate(self) -> float:
        """Moving-average success over the current stage's last ``window`` episodes (0 before any)."""
        return sum(self.recent) / len(self.recent) if self.recent else 0.0

    @property
    def done(self) -> bool:
        return self.stage == "done" or self.episodes >= self.config.max_episodes

    def record(self, difficulty: str, success: bool) -> str | None:
        """Count one finished episode; returns the new stage when it changes.

        Episodes of another difficulty than the current stage (a worker that had not yet seen the
        switch) count towards the budget but not the moving average.
        """
        self.episodes += 1
        if difficulty == self.stage:
            self.recent.append(1 if success else 0)
            while len(self.recent) > self.config.window:
                self.recent.popleft()
        full = len(self.recent) >= self.config.window
        if self.stage == "easy" and full and self.success_rate >= self.config.easy_threshold:
            return self._enter("hard")
        if self.stage == "hard" and full and self.success_rate >= self.config.hard_threshold:
            return self._enter("done")
        if self.stage != "done" and self.episodes >= self.config.max_episodes:
            return self._enter("done")
        return None

    def _enter(self, stage: str) -> str:
        self.stage = stage
        self.stage_started[stage] = self.episodes
        if stage != "done":  # "done" keeps the last stage's moving average: the run's final success
            self.recent.clear()
        return stage

    def state_dict(self) -> dict[str, Any]:
        return {
            "stage": self.stage,
            "episodes": self.episodes,
            "stage_started": dict(self.stage_started),
            "recent": list(self.recent),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if state["stage"] not in STAGES:
            raise ValueError(f"curriculum stage {state['stage']!r}: expected one of {STAGES}")
        self.stage = state["stage"]
        self.episodes = int(state["episodes"])
        self.stage_started = {str(k): int(v) for k, v in state["stage_started"].items()}
        self.recent = deque(int(x) for x in state["recent"])
