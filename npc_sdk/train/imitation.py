"""Imitation of the A* baseline before A3C: behaviour cloning from its episodes, then DAgger rounds.

A game that ships a NavMesh has a teacher for its NPCs: the A* baseline
(:class:`~npc_sdk.sim_reference.astar_agent.AStarAgent`) knows the command to send from any state. The
``pretrain`` config section starts a run from a network fitted to it:

1. **Behaviour cloning.** A* plays ``hard_episodes`` hard and ``easy_episodes`` easy tasks; every
   decision it makes on the ground is a sample (the observation, its command, and the discounted
   return of Eq. 2 from there, scaled as the learner scales it). The network fits the commands by
   cross-entropy and its value head the returns, ``epochs`` passes in shuffled batches.
2. **DAgger** (Ross et al. 2011), ``dagger_rounds`` times: the network plays ``dagger_episodes`` hard
   tasks, sampling its commands, with A*'s command played instead with probability ``dagger_beta``;
   A* labels every state it reached with the command it would send from there; the network fits the
   whole aggregated set for ``dagger_epochs`` more passes.

With ``mirror`` (the default), each fitting batch shows half its samples mirrored (:func:`mirror`): the
same state in the world reflected left to right, with turn left and turn right swapped. The task is
symmetric, so this doubles the data for free and keeps the network from preferring one side. Fitted
on the labelled states of a 640-episode pretraining for 8 epochs, it held the cross-entropy on unseen
DAgger states at 0.99 where the plain fit overfitted to 1.31 (alone: 50 % of 60 hard tasks against
43 %, within the noise of 60 tasks; docs/benchmarks.md).

A3C then starts from these weights. With ``replay_coef``, every A3C update also fits a batch of the
labelled states again, so the policy gradient refines the imitation instead of forgetting it. (Asking
A* for a label on every state A3C plays, and fitting those on-line, made the policy collapse into
turning on the spot within a few hundred updates: off the teacher's path most labels are turns;
docs/benchmarks.md.)

The pretraining's episodes are the teacher's and the network's play outside the curriculum's budget;
the run reports them (``summary.json``, ``pretrain``). Seeds: the run seed picks the task seeds of each
phase, disjoint from the workers' and from the test phase's.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from npc_sdk.errors import NpcSdkError
from npc_sdk.runtime.contract import COMMANDS, NUM_COMMANDS, linear_offsets, linear_size
from npc_sdk.sim_reference.astar_agent import AStarAgent
from npc_sdk.sim_reference.episodes import play_episode
from npc_sdk.train.agents import DaggerAgent, PolicyAgent, TeacherAgent
from npc_sdk.train.demos import Demonstrations, decode_visual
from npc_sdk.train.models import NavNet
from npc_sdk.train.pretrain_state import PretrainState

__all__ = ["choose", "collect_expert", "fit", "make_teacher", "mirror", "play", "pretrain"]


def make_teacher(env, pretrain) -> AStarAgent:
    """The privileged teacher of ``env`` as the run's :class:`~npc_sdk.train.config.PretrainConfig`
    ``pretrain`` describes it: A* that knows the props, by a distance-to-goal field."""
    return AStarAgent(
        env,
        field=True,
        turn_tolerance=pretrain.teacher_turn_tolerance,
        smooth=pretrain.teacher_smooth,
        route_weight=pretrain.teacher_route_weight,
    )


_TURNS = tuple(next(c.code for c in COMMANDS if c.name == name) for name in ("turn_left", "turn_right"))


def mirror(
    visual: np.ndarray,
    linear: np.ndarray,
    commands: np.ndarray,
    animation_status: bool = True,
    route: bool = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same states and commands in the world mirrored through a vertical plane along +x (y -> -y).

    The image is flipped left to right (``I[row, col]`` becomes ``I[row, 29 - col]``); in the linear
    sensor the y components of ``d_t`` and ``f_t`` change sign and the previous command's turn left
    and turn right swap; the command's turns swap too; with ``route``, the left components of the
    route's agent-frame directions change sign. Distances, heights, ``delta_t``, touches, link kinds
    and rewards stay. Its own inverse. Arrays: ``visual`` [N, T, H, W] (codes or values), ``linear``
    [N, T * F], ``commands`` [N]; new arrays are returned.
    """
    size = linear_size(animation_status, route)
    if linear.ndim != 2 or linear.shape[1] % size:
        raise NpcSdkError(f"linear states have shape {linear.shape}, expected [N, T * {size}]")
    offset = linear_offsets(animation_status, route)
    left, right = _TURNS
    frames = linear.reshape(len(linear), linear.shape[1] // size, size).copy()  # also for no rows
    frames[:, :, offset["goal_direction"] + 1] *= -1
    frames[:, :, offset["forward"] + 1] *= -1
    if route:  # agent-frame (forward, left, ...) vectors: the left component changes sign
        frames[:, :, offset["route_direction"] + 1] *= -1
        frames[:, :, offset["next_link_bearing"] + 1] *= -1
    prev = offset["previous_command"]
    frames[:, :, [prev + left, prev + right]] = frames[:, :, [prev + right, prev + left]]
    swap = np.arange(NUM_COMMANDS)
    swap[left], swap[right] = right, left
    return np.ascontiguousarray(visual[..., ::-1]), frames.reshape(linear.shape), swap[commands]


def collect_expert(
    env,
    teacher: AStarAgent,
    episodes: int,
    difficulty: str,
    seed0: int,
    data: Demonstrations,
    reward_scale: float = 1.0,
    gamma: float = 0.99,
    progress=None,
) -> float:
    """A* plays ``episodes`` tasks (seeds ``seed0 + k``); its grounded decisions go into ``data`` with
    their returns. Returns its success rate."""
    seeds = [seed0 + k for k in range(episodes)]
    wins = collect_expert_seeds(env, teacher, seeds, difficulty, data, reward_scale, gamma, progress)
    return wins / max(episodes, 1)


def _play_report(wins: int, lengths: list[int], episodes: int) -> dict[str, float]:
    """What a round of play reports: its success rate and mean episode length."""
    return {"success": wins / max(episodes, 1), "mean_length": float(np.mean(lengths)) if lengths else 0.0}


def collect_expert_seeds(
    env,
    teacher: AStarAgent,
    seeds: list[int],
    difficulty: str,
    data: Demonstrations,
    reward_scale: float = 1.0,
    gamma: float = 0.99,
    progress=None,
) -> int:
    """:func:`collect_expert` on the tasks of ``seeds``; returns how many A* reached."""
    wins = 0
    agent = TeacherAgent(teacher, data)
    for seed in seeds:
        episode = play_episode(env, agent, seed, difficulty)
        agent.finish(episode.rewards, reward_scale, gamma)
        wins += episode.success
        if progress is not None:
            progress(episode.success)
    return wins


def choose(
    net: NavNet, obs: dict[str, np.ndarray], greedy: bool, generator: torch.Generator, state=None
) -> tuple[int, object]:
    """The network's command for one observation (its most likely one, or one sampled) and its next
    recurrent state: pass it back with the episode's next observation (None for a feed-forward net,
    and at an episode's start)."""
    agent = PolicyAgent(net, greedy, generator)
    agent.state = state
    return agent.act(obs), agent.state


def play(net: NavNet, env, episodes: int, seed0: int, **options) -> dict[str, float]:
    """The network plays ``episodes`` tasks (seeds ``seed0 + k``; ``options`` as :func:`play_seeds`):
    its success rate and mean episode length."""
    wins, lengths = play_seeds(net, env, [seed0 + k for k in range(episodes)], **options)
    return _play_report(wins, lengths, episodes)


def play_seeds(
    net: NavNet,
    env,
    seeds: list[int],
    *,
    greedy: bool = False,
    generator: torch.Generator,
    teacher: AStarAgent | None = None,
    data: Demonstrations | None = None,
    beta: float = 0.0,
    rng: np.random.Generator | None = None,
    difficulty: str = "hard",
    progress=None,
) -> tuple[int, list[int]]:
    """The network plays the tasks of ``seeds``, sampling its commands with ``generator`` (or taking
    the most likely with ``greedy``). With a ``teacher`` and ``data``, every grounded state is labelled
    with the teacher's command (DAgger), which is played instead with probability ``beta`` (drawn from
    ``rng``). Returns how many it reached, and each episode's length."""
    wins, lengths = 0, []
    student = PolicyAgent(net, greedy, generator)
    agent = student if teacher is None else DaggerAgent(student, teacher, data, beta, rng)
    net.eval()
    for seed in seeds:
        episode = play_episode(env, agent, seed, difficulty)
        wins += episode.success
        lengths.append(episode.decisions)
        if progress is not None:
            progress(episode.success)
    net.train()
    return wins, lengths


def fit(
    net: NavNet,
    data: Demonstrations,
    epochs: int,
    rng: np.random.Generator,
    *,
    lr: float = 3e-4,
    batch: int = 128,
    value_coef: float = 0.0,
    mirror_half: bool = False,
    animation_status: bool = True,
    route: bool = False,
    progress=None,
) -> list[dict[str, float]]:
    """Fit the policy head to the commands (cross-entropy) and, with ``value_coef``, the value head to
    the known returns; Adam, shuffled batches. With ``mirror_half``, each sample of a batch is shown
    mirrored (:func:`mirror`) with probability one half. One log entry per epoch (loss, accuracy,
    seconds)."""
    visual, linear = np.stack(data.visual), np.stack(data.linear)
    commands = torch.from_numpy(np.array(data.commands, np.int64))
    returns = torch.from_numpy(np.array(data.returns, np.float32))
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    n, log = len(commands), []
    for _ in range(epochs):
        perm = rng.permutation(n)
        total, right, t0 = 0.0, 0, time.perf_counter()
        for b in range(0, n, batch):
            idx = perm[b : b + batch]
            v, lin, a = decode_visual(visual[idx]), linear[idx], commands[idx].numpy()
            if mirror_half:
                flip = rng.random(len(idx)) < 0.5  # v, lin and a are copies already (fancy indexing)
                v[flip], lin[flip], a[flip] = mirror(v[flip], lin[flip], a[flip], animation_status, route)
            target = torch.from_numpy(a)
            logits, values, _ = net(torch.from_numpy(v), torch.from_numpy(lin))
            loss = F.cross_entropy(logits, target)
            if value_coef > 0:
                g = returns[idx]
                known = ~torch.isnan(g)
                if bool(known.any()):
                    loss = loss + value_coef * 0.5 * (values[known] - g[known]).pow(2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            right += int((logits.argmax(1) == target).sum())
            if progress is not None:
                progress(len(idx))
        log.append(
            {
                "samples": n,
                "loss": round(total / n, 4),
                "accuracy": round(right / n, 4),
                "seconds": round(time.perf_counter() - t0, 1),
            }
        )
    return log


EXPERT_CHUNK = 100
"""Teacher episodes between two saves of a resumable pretraining (its phases are cut into chunks)."""


def _fit_step(
    config, net: NavNet, data: Demonstrations, epochs: int, rng, progress: bool, label: str
) -> list:
    """:func:`fit` as a pretraining step: the config's rate, value weight and mirroring, a progress bar."""
    p = config.pretrain
    bar = _bar(progress, epochs * len(data), label, unit="sample")
    fits = fit(
        net, data, epochs, rng, lr=p.lr, value_coef=config.a3c.value_coef, progress=_counter(bar),
        mirror_half=p.mirror, animation_status=config.env.animation_status, route=config.env.route,
    )  # fmt: skip
    _close(bar)
    return fits


class _Ticker:
    """Counts the episodes a pretraining step plays (and how many reached) on its progress ``bar``."""

    def __init__(self, data: Demonstrations) -> None:
        self.data, self.episodes, self.wins = data, 0, 0
        self.bar: Any = None

    def __call__(self, success: bool) -> None:
        self.episodes += 1
        self.wins += bool(success)
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(
                success=f"{self.wins / self.episodes:.2f}", samples=len(self.data), refresh=False
            )


def _plan(p, base: int) -> tuple[list[tuple[int, str, int]], list[tuple]]:
    """The pretraining's phases of teacher episodes (how many, the difficulty, the first task seed)
    and its steps: the teacher's episodes ``EXPERT_CHUNK`` at a time, the cloning, the DAgger rounds."""
    phases = [(p.hard_episodes, "hard", base), (p.easy_episodes, "easy", base + 50_000)]
    if p.upper_episodes:  # starts on upper floors and roofs (no draw at all without them)
        phases.append((p.upper_episodes, "upper", base + 75_000))
    steps: list[tuple] = [
        ("expert", difficulty, seed0 + k0, min(EXPERT_CHUNK, n - k0))
        for n, difficulty, seed0 in phases
        for k0 in range(0, n, EXPERT_CHUNK)
    ]
    steps.append(("clone",))
    steps += [("dagger", r) for r in range(p.dagger_rounds)]
    return phases, steps


def pretrain(
    config,
    net: NavNet,
    *,
    progress: bool = True,
    keep: Path | None = None,
    runner=None,
    state_dir: Path | None = None,
    resume: bool = False,
) -> dict[str, Any]:
    """Fit ``net`` in place to the A* teacher as ``config.pretrain`` says; returns the report. With
    ``keep``, the labelled states are saved there (for ``replay_coef``). With a ``runner`` (the Ray
    backend's :class:`~npc_sdk.train.ray_backend.RayEpisodes`), the episodes are played on its actors
    and only the fitting runs here; the teacher's phase gathers the same states as here, and the DAgger
    rounds draw their commands from one seeded generator per actor.

    With ``state_dir``, the pretraining is resumable: after every step (``EXPERT_CHUNK`` teacher
    episodes, the cloning, each DAgger round with its fit) the new labelled states, the network, both
    random generators and the report are saved there (:class:`PretrainState`); with ``resume``, it goes
    on after the last saved step, and ends as an uninterrupted pretraining would."""
    from npc_sdk.train.envs import make_env

    p = config.pretrain
    env = make_env(config) if runner is None else None
    teacher = make_teacher(env, p) if runner is None else None
    seed = config.seed
    rng = np.random.default_rng([seed, 7])
    generator = torch.Generator().manual_seed(seed + 7)
    base = 1_000_000 + 100_000 * (seed % 1000)  # task seeds of the pretraining, apart from the workers'
    a = config.a3c
    phases, steps = _plan(p, base)
    state = PretrainState(state_dir) if state_dir is not None else None
    data = Demonstrations()
    report: dict[str, Any] = {"fits": [], "rounds": []}
    wins = {difficulty: 0 for _, difficulty, _ in phases}
    done_steps, seconds0 = 0, 0.0
    if state is not None:
        saved = state.load(net, rng, generator, data, len(steps)) if resume else None
        if saved is None:
            state.clear()
        else:
            done_steps, report, wins, seconds0 = (saved[k] for k in ("steps", "report", "wins", "seconds"))
    t0 = time.perf_counter()
    expert_total = p.hard_episodes + p.easy_episodes + p.upper_episodes
    tick = _Ticker(data)
    if any(s[0] == "expert" for s in steps[done_steps:]):
        tick.bar = _bar(progress, expert_total, "pretrain: A* episodes")
        if tick.bar is not None:
            tick.bar.update(sum(s[3] for s in steps[:done_steps]))

    for i in range(done_steps, len(steps)):
        step, first = steps[i], len(data)
        if step[0] == "expert":
            _, difficulty, seed0, n = step
            seeds = [seed0 + k for k in range(n)]
            if runner is None:
                assert teacher is not None  # made above when no runner plays the episodes
                won = collect_expert_seeds(
                    env, teacher, seeds, difficulty, data, a.reward_scale, a.gamma, tick
                )
            else:
                won = _expert_on(runner, data, seeds, difficulty, a, tick)
            wins[difficulty] += int(won)
            if i + 1 == len(steps) or steps[i + 1][0] != "expert":
                _close(tick.bar)
                report["teacher"] = _teacher_report(phases, wins, data)
        elif step[0] == "clone":
            report["fits"] += _fit_step(
                config, net, data, p.epochs, rng, progress, "pretrain: behaviour cloning"
            )
        else:
            r = step[1]
            tick.bar = _bar(progress, p.dagger_episodes, f"pretrain: DAgger round {r + 1}/{p.dagger_rounds}")
            tick.episodes = tick.wins = 0
            seed0 = base + 100_000 + 1000 * r
            if runner is None:
                played = play(
                    net, env, p.dagger_episodes, seed0, greedy=False, generator=generator,
                    teacher=teacher, data=data, beta=p.dagger_beta, rng=rng, progress=tick,
                )  # fmt: skip
            else:
                played = _dagger_on(
                    runner, net, data, p.dagger_episodes, seed0, p.dagger_beta, seed + 7 + r, tick
                )
            _close(tick.bar)
            report["fits"] += _fit_step(
                config, net, data, p.dagger_epochs, rng, progress, f"pretrain: fit round {r + 1}"
            )
            report["rounds"].append({"round": r + 1, "labelled_play": played, "samples": len(data)})
        if state is not None:
            seconds = seconds0 + time.perf_counter() - t0
            state.save(i + 1, len(steps), first, net, rng, generator, data, report, wins, seconds)
    report["episodes"] = expert_total + p.dagger_rounds * p.dagger_episodes
    report["samples"] = len(data)
    if keep is not None:
        data.save(keep)
    report["seconds"] = round(seconds0 + time.perf_counter() - t0, 1)
    return report


def _teacher_report(phases, wins: dict[str, int], data: Demonstrations) -> dict[str, Any]:
    """The teacher's success per phase, and what it labelled."""
    rate = {difficulty: wins[difficulty] / max(n, 1) for n, difficulty, _ in phases}
    return {
        "hard_success": rate["hard"],
        "easy_success": rate["easy"],
        **({"upper_success": rate["upper"]} if "upper" in rate else {}),
        "samples": len(data),
        "command_histogram": data.histogram(),
    }


def _expert_on(runner, data: Demonstrations, seeds: list[int], difficulty: str, a, tick) -> int:
    """The teacher's episodes of ``seeds`` on the runner's actors, their states added in seed order;
    how many it reached."""
    parts, wins = runner.expert(seeds, difficulty, a.reward_scale, a.gamma)
    for part in parts:
        data.extend(part)
    for k in range(len(seeds)):
        tick(k < wins)  # the bar counts the episodes; the success shown is the chunk's
    return int(wins)


def _dagger_on(runner, net: NavNet, data, episodes: int, seed0: int, beta: float, draw_seed: int, tick):
    parts, wins, lengths = runner.dagger(net, [seed0 + k for k in range(episodes)], beta, draw_seed)
    for part in parts:
        data.extend(part)
    for k in range(episodes):
        tick(k < wins)
    return _play_report(wins, lengths, episodes)


def _bar(progress: bool, total: int, desc: str, unit: str = "ep"):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, dynamic_ncols=True, unit_scale=unit == "sample")


def _counter(bar):
    return None if bar is None else bar.update


def _close(bar) -> None:
    if bar is not None:
        bar.close()
