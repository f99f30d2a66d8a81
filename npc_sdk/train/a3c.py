"""A3C (Mnih et al. 2016): asynchronous workers, n-step returns, Hogwild updates of a shared model.

Each worker owns an environment and a local copy of the network. It syncs from the shared model,
plays ``n_steps`` decisions, computes n-step (or GAE) returns, and applies its gradient to the shared
parameters through an optimizer whose statistics live in shared memory. Episode outcomes go to the
main process, which runs the curriculum (``npc_sdk.train.trainer``).
"""

from __future__ import annotations

import math
import os
import signal
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from npc_sdk.errors import NpcSdkError
from npc_sdk.train.demos import decode_visual
from npc_sdk.train.models import ModelSpec, NavNet, select_commands

if TYPE_CHECKING:
    from npc_sdk.train.config import TrainConfig

__all__ = [
    "Report",
    "Rollout",
    "SharedAdam",
    "SharedRMSprop",
    "Worker",
    "WorkerArgs",
    "WorkerPool",
    "a3c_loss",
    "apply_gradients",
    "make_optimizer",
    "replay_loss",
    "worker_envs",
    "worker_main",
    "worker_seeds",
]


class SharedAdam(torch.optim.Adam):
    """Adam whose moment estimates and step counts are in shared memory, for Hogwild workers.

    It uses torch's fused CPU kernel: 4-6x faster than the per-tensor loop on the base network's
    2.8 M parameters (6 against 27-37 ms a step), where the update was a quarter of a worker's time.
    """

    def __init__(self, params, lr: float) -> None:
        super().__init__(params, lr=lr, fused=True)
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state[p]
                state["step"] = torch.zeros(())
                state["exp_avg"] = torch.zeros_like(p.data)
                state["exp_avg_sq"] = torch.zeros_like(p.data)
                for v in state.values():
                    v.share_memory_()


class SharedRMSprop(torch.optim.RMSprop):
    """RMSprop with shared statistics (the optimizer of the original A3C paper)."""

    def __init__(self, params, lr: float) -> None:
        super().__init__(params, lr=lr, alpha=0.99, eps=0.1)
        for group in self.param_groups:
            for p in group["params"]:
                state = self.state[p]
                state["step"] = torch.zeros(())
                state["square_avg"] = torch.zeros_like(p.data)
                for v in state.values():
                    v.share_memory_()


def make_optimizer(name: str, model: nn.Module, lr: float) -> torch.optim.Optimizer:
    return (SharedAdam if name == "adam" else SharedRMSprop)(model.parameters(), lr)


def load_shared_optimizer_state(optimizer: torch.optim.Optimizer, state: dict[str, Any]) -> None:
    """Copy a saved optimizer state into the shared tensors in place (load_state_dict would unshare them)."""
    saved = state["state"]
    params = [p for g in optimizer.param_groups for p in g["params"]]
    for i, p in enumerate(params):
        for key, value in saved[i].items():
            optimizer.state[p][key].copy_(value)
    for group, g in zip(optimizer.param_groups, state["param_groups"], strict=True):
        group["lr"] = g["lr"]


def a3c_loss(
    logits: torch.Tensor,
    values: torch.Tensor,
    actions: torch.Tensor,
    rewards: torch.Tensor,
    dones: torch.Tensor,
    bootstrap: torch.Tensor,
    gamma: float,
    gae_lambda: float,
    entropy_coef: float,
    value_coef: float,
) -> tuple[torch.Tensor, dict[str, float]]:
    """The A3C loss of one rollout of L steps.

    ``bootstrap[t]`` is V(s_{t+1}) where the episode continued past step t (the next rollout state, or
    the last state of a truncated episode) and 0 where it terminated; ``dones[t]`` marks steps after
    which the next value is not ``values[t + 1]``.
    """
    L = rewards.shape[0]
    v = values.detach()
    next_v = torch.empty_like(v)
    next_v[:-1] = v[1:]
    next_v[-1] = bootstrap[-1]
    next_v = torch.where(dones, bootstrap, next_v)
    deltas = rewards + gamma * next_v - v
    adv = torch.empty_like(v)
    running = torch.zeros(())
    for t in reversed(range(L)):
        if dones[t]:
            running = torch.zeros(())
        running = deltas[t] + gamma * gae_lambda * running
        adv[t] = running
    returns = adv + v
    logp = F.log_softmax(logits, dim=-1)
    entropy = -(logp.exp() * logp).sum(-1)
    policy_loss = -(logp.gather(1, actions[:, None]).squeeze(1) * adv).mean()
    value_loss = 0.5 * (returns - values).pow(2).mean()
    loss = policy_loss + value_coef * value_loss - entropy_coef * entropy.mean()
    stats = {"policy_loss": policy_loss, "value_loss": value_loss, "entropy": entropy.mean(), "loss": loss}
    return loss, {k: float(v.detach()) for k, v in stats.items()}


class Rollout:
    """The storage of one update: up to ``n_steps`` decisions of each of a worker's ``k`` envs.

    Per env and step it keeps the observation, the command, the (scaled) reward, whether the episode
    ended there and the bootstrap value V(s_{t+1}) (nonzero only where a truncated episode ended). At
    the end of the rollout :meth:`bootstrap` gives each env's unfinished rollout the value of its next
    state, and :meth:`close` marks every rollout's last step done, so that laid end to end
    (:meth:`flat`) no return runs from one env's rollout into the next.
    """

    def __init__(self, k: int) -> None:
        self.k = k
        self.visual: list[list[torch.Tensor]] = [[] for _ in range(k)]
        self.linear: list[list[torch.Tensor]] = [[] for _ in range(k)]
        self.actions: list[list[int]] = [[] for _ in range(k)]
        self.rewards: list[list[float]] = [[] for _ in range(k)]
        self.dones: list[list[bool]] = [[] for _ in range(k)]
        self.boots: list[list[float]] = [[] for _ in range(k)]

    def add(
        self,
        i: int,
        visual: torch.Tensor,
        linear: torch.Tensor,
        action: int,
        reward: float,
        done: bool,
        boot: float,
    ) -> None:
        self.visual[i].append(visual)
        self.linear[i].append(linear)
        self.actions[i].append(action)
        self.rewards[i].append(reward)
        self.dones[i].append(done)
        self.boots[i].append(boot)

    @property
    def played(self) -> int:
        return sum(len(x) for x in self.actions)

    def unfinished(self) -> list[int]:
        """The envs whose rollout did not end with its episode."""
        return [i for i in range(self.k) if not self.dones[i][-1]]

    def bootstrap(self, i: int, value: float) -> None:
        self.boots[i][-1] = value

    def close(self) -> None:
        for i in range(self.k):
            self.dones[i][-1] = True

    def env(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Env ``i``'s visual and linear observations and dones, as tensors."""
        return torch.stack(self.visual[i]), torch.stack(self.linear[i]), torch.tensor(self.dones[i])

    def flat(self, images: bool = True) -> dict[str, torch.Tensor]:
        """Every field with the envs' rollouts laid end to end (the observations only with ``images``:
        a recurrent core reads them env by env, :meth:`env`)."""

        def cat(xs):
            return [x for per_env in xs for x in per_env]

        out = {
            "actions": torch.tensor(cat(self.actions)),
            "rewards": torch.tensor(cat(self.rewards), dtype=torch.float32),
            "dones": torch.tensor(cat(self.dones)),
            "boots": torch.tensor(cat(self.boots), dtype=torch.float32),
        }
        if images:
            out["visual"] = torch.stack(cat(self.visual))
            out["linear"] = torch.stack(cat(self.linear))
        return out


def replay_loss(
    net: NavNet, replay: dict[str, np.ndarray], rng: np.random.Generator, batch: int
) -> torch.Tensor:
    """Cross-entropy of ``net`` on ``batch`` labelled states of the pretraining drawn with ``rng``
    (``pretrain.replay_coef``: the policy gradient refines the imitation instead of forgetting it)."""
    idx = np.sort(rng.integers(len(replay["commands"]), size=batch))
    visual = torch.from_numpy(decode_visual(replay["visual"][idx]))
    linear = torch.from_numpy(np.ascontiguousarray(replay["linear"][idx]))
    logits, _, _ = net(visual, linear, net.initial_state(len(idx)))
    return F.cross_entropy(logits, torch.from_numpy(replay["commands"][idx]))


def _episode_report(info: dict[str, Any], ret: float, length: int) -> dict[str, Any]:
    """What the main process records of a finished episode."""
    return {
        "difficulty": info["difficulty"],
        "success": bool(info["success"]),
        "return": ret,
        "length": length,
        "final_distance": info["distance"],
        "path_length": info["path_length"],
        "shortest_path": info["shortest_path"],
    }


@dataclass(frozen=True)
class Report:
    """What a worker tells the trainer on its pool's queue: an episode it finished (``kind``
    ``episode``, the payload its metrics), an update it made (``update``, its loss statistics) or why
    it failed (``error``, the message)."""

    kind: str
    rank: int
    payload: Any

    def failure(self) -> str:
        """The trainer's message for an ``error`` report."""
        return f"worker {self.rank} failed:\n{self.payload}"


class WorkerPool(Protocol):
    """What the trainer drives, whichever backend runs the workers (forked processes here, Ray actors
    in :mod:`npc_sdk.train.ray_backend`): ``count`` workers putting :class:`Report` s on ``queue``, the
    curriculum ``stage`` they read and the ``decisions`` they played (each a shared value: ``.value``)."""

    count: int
    queue: Any
    stage: Any
    decisions: Any

    def dead(self) -> str | None:
        """Why a worker (or the learner) failed, if one has."""
        ...

    def shut_down(self) -> None:
        """Stop the workers and wait for them."""
        ...


def worker_envs(config: dict[str, Any], seed: int, env_factory=None) -> tuple[TrainConfig, list]:
    """A worker's setup, in either backend: its config, torch's threads and seed, and its envs (the
    config's, or ``env_factory``'s)."""
    from npc_sdk.train.config import config_from_dict
    from npc_sdk.train.envs import make_env

    cfg = config_from_dict(config)
    torch.set_num_threads(cfg.a3c.torch_threads)
    torch.manual_seed(seed)
    build = env_factory or make_env
    return cfg, [build(cfg) for _ in range(cfg.a3c.envs_per_worker)]


@dataclass
class WorkerArgs:
    rank: int
    seed: int
    config: dict[str, Any]
    spec: dict[str, Any]
    env_factory: Callable[[Any], Any] | None = None
    """Builds each of the worker's envs from its config (default :func:`~npc_sdk.train.envs.make_env`)."""


def worker_seeds(seed: int, generation: int, count: int) -> list[int]:
    """The seeds of a run's ``count`` workers: from the run seed and how many times the run started
    (a resumed run's workers draw new tasks). Both backends use them."""
    return [int(s) for s in np.random.SeedSequence([seed, generation]).generate_state(count)]


def worker_main(
    args: WorkerArgs,
    shared: NavNet,
    optimizer: torch.optim.Optimizer,
    stage,
    stop,
    queue,
    decisions,
    replay=None,
) -> None:
    """Body of one worker process. Any exception is reported to the main process, then the worker exits."""
    # The main process handles Ctrl-C and SIGTERM and stops us (a `kill` of the whole process group
    # reaches every worker too).
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        _run_worker(args, shared, optimizer, stage, stop, queue, decisions, replay)
    except NpcSdkError as e:  # an expected failure (bad scene, bad input): its message says it all
        queue.put(Report("error", args.rank, str(e)))
        raise SystemExit(1) from None
    except Exception:
        queue.put(Report("error", args.rank, traceback.format_exc()))
        raise SystemExit(1) from None


def _obs_tensors(obs: dict[str, np.ndarray]) -> tuple[torch.Tensor, torch.Tensor]:
    return torch.from_numpy(obs["visual"]).unsqueeze(0), torch.from_numpy(obs["linear"]).unsqueeze(0)


class Worker:
    """One A3C learner: its envs, a local network, and the rollout-then-update step.

    ``env`` is one env or a list of them. With several (``a3c.envs_per_worker``), the worker steps
    them in lockstep and picks all their commands with one batched forward pass: on a CPU a
    batch-1 pass of the base network is bound by reading its 11 MB of weights, so k envs cost little
    more than one. Each update then covers k rollouts of ``n_steps``. ``difficulty`` is a callable
    giving the curriculum's current stage. The worker process runs :meth:`step` until told to stop;
    tests drive it directly. A Ray actor passes no ``shared`` network, only the ``spec`` of the one it
    plays: the learner sends it the weights of each rollout (``compute(sync=False)``).
    """

    def __init__(
        self,
        env,
        shared: NavNet | None,
        optimizer: torch.optim.Optimizer | None,
        config,
        seed: int,
        difficulty,
        replay=None,
        spec: ModelSpec | None = None,
    ) -> None:
        self.envs = list(env) if isinstance(env, (list, tuple)) else [env]
        self.replay = replay
        """Labelled states of the pretraining (``pretrain.replay_coef``): visual codes, linear, commands."""
        self.replay_coef = config.pretrain.replay_coef
        self.replay_batch = config.pretrain.replay_batch
        self.shared = shared
        self.optimizer = optimizer
        self.a = config.a3c
        self.difficulty = difficulty
        if shared is not None:
            spec = shared.spec
        if spec is None:
            raise ValueError("a Worker needs the shared network, or the spec of the one it plays (Ray)")
        self.local = NavNet(spec)
        self.review = config.curriculum.easy_review
        self.upper = config.curriculum.upper_share
        self.gen = torch.Generator().manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.obs = []
        self.to_goal = []
        """Per env: the path cost to the goal after its last step (potential-based shaping)."""
        for i, e in enumerate(self.envs):
            env_seed = (seed + 1_000_003 * i) % 2**63
            obs, info = e.reset(seed=env_seed, options={"difficulty": self._next_difficulty(difficulty())})
            self.obs.append(obs)
            self.to_goal.append(info.get("path_distance", math.nan))
        k = len(self.envs)
        self.state = self.local.initial_state(k)
        self.ep_return, self.ep_len = [0.0] * k, [0] * k

    def _next_difficulty(self, stage: str) -> str:
        """The next episode's difficulty: the stage's, or in the hard stage an easy review episode or
        an ``upper`` one (a start high up), by their shares."""
        if stage == "hard" and (self.review > 0 or self.upper > 0):
            r = self.rng.random()
            if r < self.review:
                return "easy"
            if r < self.review + self.upper:
                return "upper"
        return stage

    def _shaping(self, i: int, info: dict[str, Any], terminated: bool) -> float:
        """``path_shaping * (d_t - gamma * d_t+1)`` for env ``i``'s step (0 without path distances).

        The potential of the goal (a terminal state) is 0, so a touch pays the last step's ``d_t``.
        """
        w = self.a.path_shaping
        before = self.to_goal[i]
        after = 0.0 if terminated else info.get("path_distance", math.nan)
        self.to_goal[i] = after
        if w <= 0 or not (math.isfinite(before) and math.isfinite(after)):
            return 0.0
        return w * (before - self.a.gamma * after)

    def _act_batch(self, state):
        v = torch.from_numpy(np.stack([o["visual"] for o in self.obs]))
        li = torch.from_numpy(np.stack([o["linear"] for o in self.obs]))
        with torch.no_grad():
            logits, values, state = self.local(v, li, state)
        return v, li, logits, values, state

    def step(self) -> tuple[list[dict[str, Any]], dict[str, float] | None, int]:
        """Sync, play up to n_steps decisions in every env, update the shared model.

        Returns the episodes finished (their reports), the loss statistics, and the decisions played.
        Stops the rollout early, without an update if nothing was played, once the stage is "done".
        """
        episodes, stats, played, grads = self.compute()
        if grads is not None:
            assert self.shared is not None and self.optimizer is not None  # a process worker holds both
            apply_gradients(self.shared, self.optimizer, grads)  # Hogwild: straight into the shared model
        return episodes, stats, played

    def compute(
        self, sync: bool = True
    ) -> tuple[list[dict[str, Any]], dict[str, float] | None, int, list[torch.Tensor] | None]:
        """:meth:`step` without the update: sync, play, and the clipped gradient of the loss (one tensor
        per parameter; None when nothing was played). The Ray backend's actors return it to a learner;
        they write the learner's weights into :attr:`local` themselves and pass ``sync=False``."""
        if sync:
            if self.shared is None:
                raise ValueError(
                    "a Worker without a shared network is given its weights: compute(sync=False)"
                )
            self.local.load_state_dict(self.shared.state_dict())
        state = self.state
        state0 = None if state is None else (state[0].detach().clone(), state[1].detach().clone())
        rollout, episodes, state = self._play(state)
        self.state = state
        if rollout.played == 0:
            return episodes, None, 0, None
        unfinished = rollout.unfinished()
        if unfinished:  # bootstrap each rollout that did not end with its episode from its next state
            _, _, _, values, _ = self._act_batch(state)
            for i in unfinished:
                rollout.bootstrap(i, float(values[i]))
        rollout.close()
        loss, stats = self._loss(rollout, state0)
        if not math.isfinite(stats["loss"]):
            raise FloatingPointError(f"loss is {stats['loss']} ({stats})")
        return episodes, stats, rollout.played, self._gradients(loss)

    def _play(self, state):
        """Up to ``n_steps`` decisions in every env: the rollout, the finished episodes' reports, and
        the recurrent state after it."""
        a, local = self.a, self.local
        rollout, episodes = Rollout(len(self.envs)), []
        stopped = False
        for _ in range(a.n_steps):
            v, li, logits, _, state = self._act_batch(state)
            chosen = select_commands(logits, False, self.gen).tolist()
            for i, env in enumerate(self.envs):
                action = int(chosen[i])
                obs, reward, terminated, truncated, info = env.step(action)
                shaped = (reward + self._shaping(i, info, terminated)) * a.reward_scale
                self.ep_return[i] += reward
                self.ep_len[i] += 1
                boot = 0.0
                if truncated and not terminated:
                    with torch.no_grad():
                        s_i = None if state is None else (state[0][:, i : i + 1], state[1][:, i : i + 1])
                        boot = float(local(*_obs_tensors(obs), s_i)[1])
                rollout.add(i, v[i], li[i], action, shaped, terminated or truncated, boot)
                if terminated or truncated:
                    episodes.append(_episode_report(info, self.ep_return[i], self.ep_len[i]))
                    self.ep_return[i], self.ep_len[i] = 0.0, 0
                    stage = self.difficulty()
                    if stage == "done":
                        stopped = True
                    else:
                        obs, reset_info = env.reset(options={"difficulty": self._next_difficulty(stage)})
                        self.to_goal[i] = reset_info.get("path_distance", math.nan)
                    if state is not None:
                        state = (state[0].clone(), state[1].clone())
                        state[0][:, i] = 0.0
                        state[1][:, i] = 0.0
                self.obs[i] = obs
            if stopped:
                break
        return rollout, episodes, state

    def _loss(self, rollout: Rollout, state0) -> tuple[torch.Tensor, dict[str, float]]:
        """The A3C loss over the rollout (each env's rollout from its starting state), plus the replay
        term when there is one."""
        a, local = self.a, self.local
        flat = rollout.flat(images=not local.recurrent)
        if local.recurrent:
            parts = []
            for i in range(rollout.k):
                visual, linear, dones = rollout.env(i)
                start = (state0[0][:, i : i + 1].contiguous(), state0[1][:, i : i + 1].contiguous())
                parts.append(local.forward_sequence(visual, linear, start, dones))
            logits = torch.cat([p[0] for p in parts])
            values = torch.cat([p[1] for p in parts])
        else:
            logits, values = local.forward_sequence(flat["visual"], flat["linear"], None, flat["dones"])
        loss, stats = a3c_loss(
            logits,
            values,
            flat["actions"],
            flat["rewards"],
            flat["dones"],
            flat["boots"],
            a.gamma,
            a.gae_lambda,
            a.entropy_coef,
            a.value_coef,
        )
        if self.replay is not None and self.replay_coef > 0:
            extra = replay_loss(local, self.replay, self.rng, self.replay_batch)
            loss = loss + self.replay_coef * extra
            stats["replay"] = float(extra.detach())
            stats["loss"] = float(loss.detach())
        return loss, stats

    def _gradients(self, loss: torch.Tensor) -> list[torch.Tensor]:
        """Backward through the local network and clip: the gradient, one tensor per parameter."""
        local = self.local
        local.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(local.parameters(), self.a.max_grad_norm)
        return [p.grad for p in local.parameters()]  # type: ignore[misc]  # every parameter is in the loss


def apply_gradients(model: NavNet, optimizer: torch.optim.Optimizer, grads: list[torch.Tensor]) -> None:
    """One optimizer step of ``model`` with a worker's gradient (``grads`` in ``parameters()`` order)."""
    optimizer.zero_grad()
    for p, g in zip(model.parameters(), grads, strict=True):
        p._grad = g
    optimizer.step()


def _run_worker(args: WorkerArgs, shared: NavNet, optimizer, stage, stop, queue, decisions, replay) -> None:
    from npc_sdk.train.curriculum import STAGES

    config, envs = worker_envs(args.config, args.seed, args.env_factory)
    worker = Worker(envs, shared, optimizer, config, args.seed, lambda: STAGES[stage.value], replay)
    parent = os.getppid()
    while not stop.is_set() and os.getppid() == parent:  # a main process killed with -9 leaves no workers
        episodes, stats, played = worker.step()
        for e in episodes:
            queue.put(Report("episode", args.rank, e))
        if stats is not None:
            with decisions.get_lock():
                decisions.value += played
            queue.put(Report("update", args.rank, stats))
        if STAGES[stage.value] == "done":
            break
