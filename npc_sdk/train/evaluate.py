"""The test phase of section V: a frozen policy, obstacles placed at random, seeds disjoint from training.

Reports the success rate with its 95 % Wilson interval, the mean episode length, the path walked, SPL
(Anderson et al. 2018, with the walkable graph's shortest paths), a Fig. 10-style moving-average curve,
and optionally Fig. 11-style pictures of the first episodes.

Three agents play the same episodes: a trained policy (``agent="policy"``), or the classic baseline
(``agent="astar"``: A* on the walkable graph and a path follower, through the same six commands,
controller and animations; :mod:`npc_sdk.sim_reference.astar_agent`), which knows every obstacle and
prop, or the same follower on the stale route (``agent="astar-stale"``: it plans on the scene as baked,
as the route does, and never learns of the boxes placed since).

``props`` places that many boxes on each episode's route (the product's condition, route-guided
policies; the route does not know them); ``obstacles`` keeps the paper's random boxes. The report
gives the counts actually placed, per episode, since a short route has no room for every prop.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from npc_sdk.errors import NpcSdkError
from npc_sdk.io import atomic_write_text
from npc_sdk.runtime.contract import TensorNames
from npc_sdk.runtime.route import RouteParams
from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.episodes import play_episode
from npc_sdk.task_params import PROP_LAYOUTS, ROUTE_SOURCES
from npc_sdk.train.agents import PolicyAgent
from npc_sdk.train.checkpoint import build_model, load_checkpoint
from npc_sdk.train.config import EVAL_AGENTS, PRESETS, TrainConfig, config_from_dict
from npc_sdk.train.envs import make_env
from npc_sdk.train.models import NavNet

__all__ = [
    "AGENTS",
    "EVAL_SEED_BASE",
    "FAILURE_CLASSES",
    "EvalReport",
    "evaluate",
    "failure_class",
    "onnx_player",
    "wilson_interval",
]

AGENTS = EVAL_AGENTS

TRIP_MAX_DECISIONS = 20_000
"""Decision cap of an open-world trip's test episode: above any trip's time limit (3 x the walk)."""

EVAL_SEED_BASE = 2**40
"""Test-phase episode seeds start here; training seeds are 32-bit, so the two never meet."""


FAILURE_CLASSES = ("stuck at a prop", "turning in place", "stuck at a wall", "wrong floor", "out of time")
"""How a failed episode ended (:func:`failure_class`), in the order they are tested:

- ``stuck at a prop``: hardly moved in its last 3 s (under 1 m), within 0.5 m of a prop or box;
- ``turning in place``: hardly moved in its last 5 s, most of its last 50 commands turns;
- ``stuck at a wall``: hardly moved in its last 5 s otherwise (a wall, a riser, an edge);
- ``wrong floor``: still moving, on another floor than the goal's (over 1 m above or below it);
- ``out of time``: still moving on the goal's floor when the time ran out (slow, or a detour)."""


def failure_class(trajectory: list, goal: tuple[float, float, float], obstacles, body_radius: float) -> str:
    """The :data:`FAILURE_CLASSES` entry of a failed episode from its decisions ``(x, y, z, command,
    grounded)``, its goal and the boxes in its way."""
    pts = np.array([p[:3] for p in trajectory], float)
    commands = [p[3] for p in trajectory[-50:]]
    x, y, z = pts[-1]

    def moved(decisions: int) -> float:
        back = pts[-min(decisions, len(pts)) :]
        return float(np.max(np.hypot(back[:, 0] - x, back[:, 1] - y)))

    if moved(30) < 1.0 and obstacles:
        near = (
            min(
                math.hypot(max(o.x0 - x, 0.0, x - o.x1), max(o.y0 - y, 0.0, y - o.y1))
                for o in obstacles
                if o.bottom - 0.5 <= z <= o.top
            )
            if any(o.bottom - 0.5 <= z <= o.top for o in obstacles)
            else math.inf
        )
        if near <= body_radius + 0.5:
            return "stuck at a prop"
    if moved(50) < 1.0:
        turns = sum(c in (2, 3) for c in commands)
        return "turning in place" if turns >= 0.6 * len(commands) else "stuck at a wall"
    if abs(z - goal[2]) > 1.0:
        return "wrong floor"
    return "out of time"


def wilson_interval(successes: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion (95 % by default)."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


@dataclass
class EvalReport:
    checkpoint: str
    """The policy's checkpoint ("" for the A* baseline)."""
    agent: str
    preset: str
    difficulty: str
    episodes: int
    seed: int
    obstacles: int
    """Random obstacles asked for per episode (the paper's test phase)."""
    props: int
    """Props asked for per episode on the route (route-guided condition)."""
    greedy: bool
    success_rate: float
    success_ci95: tuple[float, float]
    mean_length: float
    spl: float
    mean_path_length: float
    """Metres walked per episode, mean over all episodes."""
    mean_shortest_path: float
    """Metres of the graph's shortest path per episode (ℓ of SPL), mean over all episodes."""
    successes: list[int]
    lengths: list[int]
    final_distances: list[float]
    """Metres from the goal when each episode ended."""
    path_lengths: list[float]
    """Metres walked in each episode (p of SPL)."""
    shortest_paths: list[float]
    """Metres of each episode's shortest path (ℓ of SPL)."""
    output_dir: str
    placed_obstacles: list[int] = field(default_factory=list)
    """Boxes in each episode (random obstacles and props): fewer than asked where no room was found."""
    placed_props: list[int] = field(default_factory=list)
    """Props in each episode."""
    max_decisions: int = 0
    """The episode's decision cap (each episode also ends at its time limit, spec/reward.md)."""
    replan: bool = False
    """The env planned a new route on ``off_route``, as a host does."""
    replans: list[int] = field(default_factory=list)
    """New routes planned in each episode (with ``replan``)."""
    blocked_replans: list[int] = field(default_factory=list)
    """Of those, the ones planned because the NPC was blocked on its route (``spec/route.md``)."""
    goal_horizon: float | None = None
    """The route's goal horizon the episodes were played with (m; None without a route)."""
    prop_layout: str = "route"
    """Where the props stood (``task_params.PROP_LAYOUTS``)."""
    route_source: str = "sdk"
    """Where the routes came from (``task_params.ROUTE_SOURCES``)."""
    route_sources: list[str] = field(default_factory=list)
    """Each episode's route source (``recast`` falls back to ``sdk`` where the NavMesh finds no way)."""
    failure_classes: list[str] = field(default_factory=list)
    """Each episode's failure class (``FAILURE_CLASSES``; "" for a success): how the misses failed."""

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def failure_counts(self) -> dict[str, int]:
        """How many of the failures fell in each class, most first."""
        counts = Counter(c for c in self.failure_classes if c)
        return dict(counts.most_common())


class _OnnxPlayer:
    """An exported policy behind the network's call (``logits, value, state``), so that the test phase
    plays it exactly as it plays a checkpoint: same inputs, same seeded draw of the command."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.route_params = policy.contract.route
        """The policy's route parameters (None when it is not route-guided): its env's."""

    def initial_state(self, batch: int):
        return self.policy.initial_state(batch)

    def __call__(self, visual: torch.Tensor, linear: torch.Tensor, state):
        out = self.policy.run(visual.numpy(), linear.numpy().reshape(len(linear), -1), state)
        if self.policy.contract.recurrent:
            state = (out[TensorNames.H_OUT], out[TensorNames.C_OUT])
        return torch.from_numpy(out[TensorNames.LOGITS]), torch.from_numpy(out[TensorNames.VALUE]), state


def onnx_player(path: str | Path) -> tuple[_OnnxPlayer, TrainConfig]:
    """An exported policy (``npc-sdk export``) to play in the reference sim, and the config of its env:
    its preset's (``training`` metadata), with the observation the metadata gives (frame stack,
    animation status, route, ray range, alpha, decision interval). The reference sim's controller and
    animation graph must be the ones the policy was exported with; the env takes the policy's route
    parameters (``policy.contract.route``)."""
    from npc_sdk.anim_graph import default_graph
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.runtime.policy import OnnxPolicy

    policy = OnnxPolicy(path)
    c = policy.contract
    meta = c.metadata
    try:
        training = json.loads(meta.get("training", "{}"))
        observation = json.loads(meta["observation"])
        controller = json.loads(meta["controller_params"])
        max_range, alpha = float(observation["max_range"]), float(observation["alpha"])
        if not isinstance(training, dict):
            raise TypeError("training is not an object")
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as e:
        raise NpcSdkError(
            f"{path}: metadata training, observation or controller_params unreadable ({e})"
        ) from None
    preset = training.get("preset")
    config = config_from_dict({"preset": preset if preset in PRESETS else "base"}, file=str(path))
    params = ControllerParams()
    if controller != params.to_dict():
        raise NpcSdkError(f"{path}: metadata controller_params differ from the reference sim's controller")
    if meta.get("anim_graph") != default_graph().to_json():
        raise NpcSdkError(f"{path}: metadata anim_graph differs from the reference sim's animation graph")
    env = config.env
    env.frame_stack, env.animation_status = c.frame_stack, c.animation_status
    env.route = c.route is not None
    env.max_range, env.alpha = max_range, alpha
    env.ticks_per_decision = round(c.decision_interval / params.tick)
    if isinstance(training.get("scene"), str):
        env.scene = training["scene"]
    if not env.route:
        env.route_replan = False
    return _OnnxPlayer(policy), config


def evaluate(
    source: str | Path | None = None,
    *,
    agent: str = "policy",
    scene: str | None = None,
    episodes: int = 100,
    seed: int = 0,
    difficulty: str = "hard",
    obstacles: int = 8,
    props: int | None = None,
    max_decisions: int | None = None,
    replan: bool | None = None,
    goal_horizon: float | None = None,
    prop_layout: str | None = None,
    route_source: str | None = None,
    greedy: bool = False,
    render: int = 0,
    out: str | Path | None = None,
    progress: bool = True,
) -> EvalReport:
    """Run the test phase of the checkpoint, run directory or exported policy (``.onnx``, played
    through onnxruntime: :func:`onnx_player`) ``source``, or of the A* baseline.

    ``scene`` overrides the scene the policy trained on (the A* baseline's default is the city).
    ``props`` defaults to the route-guided policies' 3 (``env.route_props`` of their config) and to 0
    otherwise. ``max_decisions`` caps an episode (default: the run's, 500; for ``trip`` tasks
    ``TRIP_MAX_DECISIONS``, so that the time limit in proportion to the path decides). ``replan``:
    on ``off_route`` the env plans a new route from where the character stands, as a host does
    (default: the run's ``env.route_replan``; off for the A* baselines, which plan for themselves).
    The route becomes features with the exported policy's ``route`` metadata, else this contract's
    :class:`~npc_sdk.runtime.route.RouteParams`; ``goal_horizon`` replaces their goal horizon, an
    ablation (0: the goal fields see the goal however far). ``prop_layout`` places the props as
    ``task_params.PROP_LAYOUTS`` says (default: the run's ``env.prop_layout``, ``route``).
    ``route_source`` (``sdk``, ``recast``): where the routes come from (default: the run's
    ``env.route_source``); ``recast`` plays the same tasks and props as ``sdk``. Each failure is
    classed (``FAILURE_CLASSES``).
    """
    setup = _resolve(
        source,
        agent=agent,
        scene=scene,
        episodes=episodes,
        obstacles=obstacles,
        props=props,
        max_decisions=max_decisions,
        replan=replan,
        goal_horizon=goal_horizon,
        prop_layout=prop_layout,
        route_source=route_source,
        difficulty=difficulty,
    )
    torch.set_num_threads(1)
    env = make_env(
        setup.config,
        random_obstacles=obstacles,
        props=setup.props,
        replan=setup.replan,
        test=True,
        route_params=setup.route_params,
        prop_layout=setup.layout,
    )
    player = (
        PolicyAgent(setup.model, greedy)
        if agent == "policy"
        else AStarAgent(env, knows_obstacles=agent == "astar")
    )
    out_dir = Path(out) if out else setup.default_out / f"eval-{difficulty}-seed{seed}"
    out_dir.mkdir(parents=True, exist_ok=True)
    tally = _Tally()
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=episodes, unit="ep", desc=f"eval {setup.label} {difficulty}", dynamic_ncols=True)
    for i in range(episodes):
        episode = play_episode(env, player, EVAL_SEED_BASE + seed * 1_000_003 + i, difficulty)
        tally.add(env, episode.info, record=i < render)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(success=f"{np.mean(tally.successes):.2f}", refresh=False)
    if bar is not None:
        bar.close()
    report = tally.report(
        setup,
        agent=agent,
        difficulty=difficulty,
        seed=seed,
        obstacles=obstacles,
        greedy=greedy,
        output_dir=out_dir,
        max_decisions=env.max_decisions,
    )
    _write(report, tally.records, env, out_dir)
    return report


@dataclass
class _Setup:
    """What :func:`evaluate` resolved from its arguments before playing: the env's config, the network
    (None for the A* agents) and the conditions of the episodes."""

    config: TrainConfig
    model: Any
    checkpoint: str
    label: str
    default_out: Path
    props: int
    replan: bool
    route_params: RouteParams | None
    layout: str


def _resolve(
    source,
    *,
    agent: str,
    scene: str | None,
    episodes: int,
    obstacles: int,
    props: int | None,
    max_decisions: int | None,
    replan: bool | None,
    goal_horizon: float | None,
    prop_layout: str | None,
    route_source: str | None,
    difficulty: str,
) -> _Setup:
    """Load the policy and check every argument against it (nothing is played or written)."""
    if agent not in AGENTS:
        raise NpcSdkError(f"agent {agent!r}: expected one of {', '.join(AGENTS)}")
    if agent != "policy" and source is not None:
        raise NpcSdkError(f"agent {agent} plays without a policy: leave out {source}")
    model: _OnnxPlayer | NavNet | None = None
    if agent == "policy":
        if source is None:
            raise NpcSdkError(
                "evaluating a policy needs a run directory, a checkpoint or an exported .onnx "
                "(or the agent astar)"
            )
        if Path(source).suffix == ".onnx":
            player, config = onnx_player(source)
            model, policy_route = player, player.route_params
            checkpoint, label = str(source), config.preset
            default_out = Path("runs") / Path(source).stem
        else:
            ckpt = load_checkpoint(source)
            config = config_from_dict(ckpt["config"], file=ckpt["path"])
            model = build_model(ckpt).eval()
            policy_route = None  # a checkpoint plays with this contract's route parameters
            checkpoint, label = str(ckpt["path"]), config.preset
            default_out = Path(ckpt["path"]).parent.parent
    else:
        config, checkpoint, label = TrainConfig(), "", agent
        policy_route = None
        default_out = Path("runs") / agent
    if scene is not None:
        config.env.scene = scene
    if props is None:
        props = config.env.route_props if config.env.route else 0
    if max_decisions is None and difficulty == "trip":
        max_decisions = TRIP_MAX_DECISIONS
    if max_decisions is not None:
        if max_decisions < 1:
            raise NpcSdkError(f"max_decisions {max_decisions}: expected at least 1")
        config.env.max_decisions = max_decisions
    if props < 0 or obstacles < 0 or episodes < 1:
        raise NpcSdkError(
            f"episodes {episodes}, obstacles {obstacles}, props {props}: expected episodes >= 1, "
            "obstacles >= 0 and props >= 0"
        )
    if props and agent != "policy":
        config.env.route = True  # the props stand on the route, so the baseline's episodes have one
    if props and not config.env.route:
        raise NpcSdkError(f"{checkpoint}: props stand on a route; this policy is not route-guided")
    if replan is None:
        replan = config.env.route_replan if agent == "policy" else False
    if replan and not config.env.route:
        raise NpcSdkError(f"{checkpoint or agent}: replanning needs a route; this policy is not route-guided")
    route_params = None
    if config.env.route:
        route_params = policy_route or RouteParams()
        if goal_horizon is not None:
            route_params = dataclasses.replace(route_params, goal_horizon=float(goal_horizon))
    elif goal_horizon is not None:
        raise NpcSdkError(
            f"{checkpoint or agent}: a goal horizon needs a route; this policy is not route-guided"
        )
    if prop_layout is not None and prop_layout not in PROP_LAYOUTS:
        raise NpcSdkError(f"prop layout {prop_layout!r}: expected one of {', '.join(PROP_LAYOUTS)}")
    layout = prop_layout or config.env.prop_layout
    if route_source is not None:
        if route_source not in ROUTE_SOURCES:
            raise NpcSdkError(f"route source {route_source!r}: expected one of {', '.join(ROUTE_SOURCES)}")
        if not config.env.route and agent == "policy":
            raise NpcSdkError(f"{checkpoint}: a route source needs a route; this policy is not route-guided")
        config.env.route = True
        config.env.route_source = route_source
    return _Setup(
        config=config,
        model=model,
        checkpoint=checkpoint,
        label=label,
        default_out=default_out,
        props=props,
        replan=bool(replan),
        route_params=route_params,
        layout=layout,
    )


class _Tally:
    """Each episode's figures, as the test phase plays them."""

    def __init__(self) -> None:
        self.successes: list[int] = []
        self.lengths: list[int] = []
        self.distances: list[float] = []
        self.walked: list[float] = []
        self.shortest: list[float] = []
        self.spl_terms: list[float] = []
        self.placed: list[int] = []
        self.placed_props: list[int] = []
        self.replans: list[int] = []
        self.blocked_replans: list[int] = []
        self.failures: list[str] = []
        self.sources: list[str] = []
        self.records: list[dict] = []

    def add(self, env, info: dict, record: bool) -> None:
        """The episode ``env`` just played, ending with ``info``; ``record``: keep its picture's data."""
        task = env.task
        s = int(info["success"])
        self.successes.append(s)
        self.failures.append(
            "" if s else failure_class(env.trajectory, task.goal, task.obstacles, env.params.body_radius)
        )
        self.placed.append(len(task.obstacles))
        self.placed_props.append(task.props)
        self.replans.append(env.replans)
        self.sources.append(task.route_source)
        self.blocked_replans.append(env.blocked_replans)
        self.lengths.append(int(info["decisions"]))
        self.distances.append(round(float(info["distance"]), 6))
        self.walked.append(round(float(info["path_length"]), 6))
        shortest = float(info["shortest_path"])
        self.shortest.append(shortest)
        self.spl_terms.append(
            s * shortest / max(float(info["path_length"]), shortest) if shortest > 0 else float(s)
        )
        if record:
            from npc_sdk.sim_reference.episodes import overlay

            self.records.append(
                overlay(
                    {
                        "points": env.trajectory,
                        "goal": task.goal,
                        "obstacles": list(task.obstacles),
                        **({"route": task.route.waypoints.tolist()} if task.route is not None else {}),
                        "replanned": [r.waypoints.tolist() for r in getattr(env, "replanned", ())],
                    }
                )
            )

    def report(self, setup: _Setup, *, agent, difficulty, seed, obstacles, greedy, output_dir, max_decisions):
        n = len(self.successes)
        n_succ = int(sum(self.successes))
        config = setup.config
        return EvalReport(
            checkpoint=setup.checkpoint,
            agent=agent,
            preset=setup.label,
            difficulty=difficulty,
            episodes=n,
            seed=seed,
            obstacles=obstacles,
            props=setup.props,
            greedy=greedy,
            success_rate=n_succ / n,
            success_ci95=wilson_interval(n_succ, n),
            mean_length=float(np.mean(self.lengths)),
            spl=float(np.mean(self.spl_terms)),
            mean_path_length=float(np.mean(self.walked)),
            mean_shortest_path=float(np.mean(self.shortest)),
            successes=self.successes,
            lengths=self.lengths,
            final_distances=self.distances,
            path_lengths=self.walked,
            shortest_paths=[round(x, 6) for x in self.shortest],
            output_dir=str(output_dir),
            placed_obstacles=self.placed,
            placed_props=self.placed_props,
            max_decisions=max_decisions,
            replan=setup.replan,
            replans=self.replans,
            blocked_replans=self.blocked_replans,
            goal_horizon=None if setup.route_params is None else setup.route_params.goal_horizon,
            prop_layout=setup.layout,
            failure_classes=self.failures,
            route_source=config.env.route_source if config.env.route else "sdk",
            route_sources=self.sources,
        )


def _write(report: EvalReport, records: list[dict], env, out_dir: Path) -> None:
    """eval.json, the Fig. 10-style curve and the pictures of the recorded episodes."""
    label, difficulty = report.preset, report.difficulty
    atomic_write_text(out_dir / "eval.json", json.dumps(report.to_dict(), indent=2) + "\n")
    from npc_sdk.plotting import plot_success_curves

    plot_success_curves(
        {f"{label} ({difficulty}, test phase)": report.successes},
        out_dir / "test_success.png",
        title=f"Test-phase success, moving average (Fig. 10 style): {report.success_rate:.2f} "
        f"[{report.success_ci95[0]:.2f}, {report.success_ci95[1]:.2f}]",
    )
    if records:
        from npc_sdk.sim_reference.render import fit_view, render_scene

        for k, rec in enumerate(records):
            render_scene(
                env.scene,
                env.world.heightfield,
                out_dir / f"episode_{k:03d}.png",
                trajectories=[rec],
                title=f"{label}, {difficulty} test episode {k}: "
                f"{'success' if report.successes[k] else 'failure'} in {report.lengths[k]} decisions",
                view=fit_view([rec]),
            )
