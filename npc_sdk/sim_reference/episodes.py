"""Episodes: the one loop every agent plays through (:func:`play_episode`), and recorded episodes,
which keep what a Fig. 11-style picture needs.

An agent is anything with ``reset(seed)`` (after ``env.reset``: a new task) and ``act(obs) -> command``
(:class:`Agent`): the A* follower (``astar_agent.AStarAgent``), a scripted policy
(:class:`FunctionAgent`), a trained network (``npc_sdk.train.agents``), a teacher that labels states.

An episode record is JSON-friendly: ``{"scene", "seed", "difficulty", "goal", "success",
"decisions", "points": [[x, y, z, command, grounded], ...], "obstacles": [[x0, y0, z0, x1, y1, z1],
...]}``. Two built-in policies serve demos and smoke tests: ``random`` (uniform commands) and
``greedy`` (turn towards the goal, walk, jump forward when blocked): a scripted agent, not a learned one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write_text
from npc_sdk.runtime.contract import linear_fields
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.world import Obstacle

if TYPE_CHECKING:
    from npc_sdk.sim_reference.family import SceneFamily

__all__ = [
    "POLICIES",
    "Agent",
    "Episode",
    "FunctionAgent",
    "greedy_policy",
    "load_episode",
    "play_episode",
    "record_episode",
    "save_episode",
]

Policy = Callable[[dict[str, np.ndarray], np.random.Generator], int]


class Agent(Protocol):
    """What plays an episode: told of each new task, then asked for one command per decision."""

    def reset(self, seed: int) -> object:
        """A new task began (``env.reset`` was called with ``seed``)."""
        ...

    def act(self, obs: dict[str, np.ndarray]) -> int:
        """The command (``runtime.contract.COMMANDS``) for this observation."""
        ...


@dataclass
class Episode:
    """What :func:`play_episode` hands back: the last step's ``info`` and each step's Eq. 2 reward."""

    info: dict[str, Any]
    rewards: list[float] = field(default_factory=list)

    @property
    def decisions(self) -> int:
        return len(self.rewards)

    @property
    def success(self) -> bool:
        return bool(self.info["success"])


def play_episode(env: NavEnv | SceneFamily, agent: Agent, seed: int, difficulty: str) -> Episode:
    """Reset ``env`` to the task of ``seed`` and ``difficulty``, then let ``agent`` play it to its end
    (the goal reached, or the time limit or decision cap). The one episode loop of the test phase,
    the imitation's teacher and student, and the recorded episodes."""
    obs, info = env.reset(seed=seed, options={"difficulty": difficulty})
    agent.reset(seed)
    episode, done = Episode(info), False
    while not done:
        obs, reward, terminated, truncated, episode.info = env.step(agent.act(obs))
        episode.rewards.append(float(reward))
        done = terminated or truncated
    return episode


class FunctionAgent:
    """A policy function ``policy(obs, rng) -> command`` as an :class:`Agent`; its generator is seeded
    with each episode's seed."""

    def __init__(self, policy: Policy) -> None:
        self.policy = policy
        self.rng = np.random.default_rng(0)

    def reset(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: dict[str, np.ndarray]) -> int:
        return self.policy(obs, self.rng)


def _slices(animation_status: bool) -> dict[str, slice]:
    out, i = {}, 0
    for f in linear_fields(animation_status):
        out[f.name] = slice(i, i + f.size)
        i += f.size
    return out


def greedy_policy(animation_status: bool = True) -> Policy:
    """A scripted agent: turn towards the goal, walk, jump forward when a wall is touched."""
    s = _slices(animation_status)
    size = s["reward"].stop

    def act(obs: dict[str, np.ndarray], rng: np.random.Generator) -> int:
        frame = obs["linear"][-size:]
        d = frame[s["goal_direction"]]
        f = frame[s["forward"]]
        if frame[s["touch_wall"]][0] > 0.5:
            return 5
        planar = math.hypot(d[0], d[1])
        if planar < 1e-6:
            return 4  # the goal is straight above: jump
        # Steer in the plane: the goal may be above (on a roof), which lowers f . d.
        cross = (f[0] * d[1] - f[1] * d[0]) / planar
        dot = (f[0] * d[0] + f[1] * d[1]) / planar
        if dot < 0.97:
            return 2 if cross > 0 else 3
        return 0

    return act


def random_policy(obs: dict[str, np.ndarray], rng: np.random.Generator) -> int:
    return int(rng.integers(6))


POLICIES = {"greedy": greedy_policy, "random": lambda animation_status=True: random_policy}


def record_episode(env: NavEnv, policy: Policy, seed: int, difficulty: str = "easy") -> dict[str, Any]:
    """Play one episode with ``policy`` and return its record."""
    info = play_episode(env, FunctionAgent(policy), seed, difficulty).info
    task = env.task
    assert task is not None
    return {
        "scene": env.scene.name,
        "seed": seed,
        "difficulty": difficulty,
        "goal": list(task.goal),
        "success": bool(info["success"]),
        "decisions": int(info["decisions"]),
        "path_length": float(info["path_length"]),
        "shortest_path": float(task.shortest_path),
        "points": [[float(x), float(y), float(z), int(c), bool(g)] for x, y, z, c, g in env.trajectory],
        "obstacles": [[o.x0, o.y0, o.bottom, o.x1, o.y1, o.top] for o in task.obstacles],
    }


def save_episode(record: dict[str, Any], path: str | Path) -> Path:
    return atomic_write_text(path, json.dumps(record) + "\n")


def load_episode(path: str | Path) -> dict[str, Any]:
    p = Path(path)
    try:
        rec = json.loads(p.read_text())
        points = [tuple(pt) for pt in rec["points"]]
        goal = tuple(rec["goal"])
        obstacles = _obstacles(rec.get("obstacles", []))
    except (OSError, ValueError, KeyError, TypeError, IndexError) as e:
        raise NpcSdkError(f"{p}: not an episode record ({e}); expected JSON with points and goal") from e
    return {**rec, "points": points, "goal": goal, "obstacles": obstacles}


def overlay(record: dict[str, Any]) -> dict[str, Any]:
    """The parts of a record that :func:`~npc_sdk.sim_reference.render.render_scene` draws."""
    return {
        "points": record["points"],
        "goal": tuple(record["goal"]),
        "obstacles": _obstacles(record.get("obstacles", [])),
        "route": record.get("route"),
        "replanned": record.get("replanned") or [],
    }


def _obstacles(raw: list) -> list[Obstacle]:
    """Obstacles from a record: Obstacle objects as they are, ``[x0, y0, z0, x1, y1, z1]`` rows converted."""
    return [o if isinstance(o, Obstacle) else Obstacle(o[0], o[1], o[3], o[4], o[2], o[5]) for o in raw]
