"""The training side's agents (``sim_reference.episodes.Agent``: ``reset(seed)``, ``act(obs)``), all
played by ``sim_reference.episodes.play_episode``:

- :class:`PolicyAgent`: a network (a ``NavNet``, or an exported policy behind the same call) picks the
  command, sampled or greedy, its recurrent state carried through the episode;
- :class:`TeacherAgent`: the A* teacher plays and labels every grounded state it decides in (behaviour
  cloning's demonstrations);
- :class:`DaggerAgent`: a student plays while the teacher labels its states, the teacher's command
  played instead with probability ``beta`` (DAgger).
"""

from __future__ import annotations

import numpy as np
import torch

from npc_sdk.train.models import select_commands

__all__ = ["DaggerAgent", "PolicyAgent", "TeacherAgent"]


class PolicyAgent:
    """A network's commands: ``net(visual, linear, state) -> (logits, value, state)``, the most likely
    command with ``greedy``, else one drawn from ``generator`` (given: shared by every episode; None:
    a generator seeded with each episode's seed). The recurrent state starts anew each episode."""

    def __init__(self, net, greedy: bool = False, generator: torch.Generator | None = None) -> None:
        self.net = net
        self.greedy = greedy
        self.shared = generator
        self.generator = generator if generator is not None else torch.Generator().manual_seed(0)
        self.state = None

    def reset(self, seed: int) -> None:
        if self.shared is None:
            self.generator = torch.Generator().manual_seed(seed)
        self.state = self.net.initial_state(1)

    def act(self, obs: dict[str, np.ndarray]) -> int:
        with torch.no_grad():
            logits, _, self.state = self.net(
                torch.from_numpy(obs["visual"])[None], torch.from_numpy(obs["linear"])[None], self.state
            )
        return int(select_commands(logits, self.greedy, self.generator)[0])


class TeacherAgent:
    """The A* ``teacher`` plays; each state it decides in on the ground goes into ``data`` with its
    command (in the air every command is ignored: it sends forward, unlabelled). After the episode,
    :meth:`finish` gives the labelled states their returns."""

    def __init__(self, teacher, data) -> None:
        self.teacher, self.data = teacher, data
        self.start, self.decisions = 0, 0
        self.steps: list[int] = []

    def reset(self, seed: int) -> None:
        self.teacher.reset()
        self.start, self.steps, self.decisions = len(self.data), [], 0

    def act(self, obs: dict[str, np.ndarray]) -> int:
        command = self.teacher.label()
        if command is None:
            command = 0
        else:
            self.steps.append(self.decisions)
            self.data.add(obs, command)
        self.decisions += 1
        return command

    def finish(self, rewards: list[float], reward_scale: float, gamma: float) -> None:
        """The discounted returns (of ``rewards`` times ``reward_scale``) of the states labelled."""
        self.data.set_returns(self.start, [r * reward_scale for r in rewards], self.steps, gamma)


class DaggerAgent:
    """The ``student`` (an :class:`PolicyAgent`) plays; the ``teacher`` labels each grounded state into
    ``data`` (when given), and its command is played instead with probability ``beta`` (drawn from
    ``rng``)."""

    def __init__(self, student: PolicyAgent, teacher, data=None, beta: float = 0.0, rng=None) -> None:
        self.student, self.teacher, self.data, self.beta, self.rng = student, teacher, data, beta, rng

    def reset(self, seed: int) -> None:
        self.student.reset(seed)
        self.teacher.reset()

    def act(self, obs: dict[str, np.ndarray]) -> int:
        command = self.student.act(obs)
        label = self.teacher.label()
        if label is not None:
            if self.data is not None:
                self.data.add(obs, label)
            if self.rng is not None and self.beta > 0 and self.rng.random() < self.beta:
                command = label
        return command
