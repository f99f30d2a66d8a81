"""Fixtures of the native core's tests."""

from __future__ import annotations

import json
from importlib import resources

import pytest

from npc_sdk.runtime import CharacterController


@pytest.fixture
def conformance_script(tmp_path):
    """The conformance driver's inputs (the shipped contract and a 300-step script with a bad call
    at step 150) and the Python controller's outputs for each step: ``(contract, script, expected)``."""
    contract = tmp_path / "contract.json"
    contract.write_text(
        json.dumps(json.loads(resources.files("npc_sdk.policies").joinpath("guided.npc.json").read_text()))
    )
    lines, py = ["reset 1.5 -2 0 0.3"], CharacterController(x=1.5, y=-2, z=0, yaw=0.3)
    expected = []
    for i in range(300):
        command, support, dt = (i // 25) % 7 - 1, (0.0, 0.25, 0.5)[i // 100], (1 / 60, 0.05, 0.1)[i % 3]
        lines.append(f"step {command} {support!r} {dt!r}")
        expected.append(py.step(command, support, dt))
        if i == 150:
            lines.append("bad")
    script = tmp_path / "script.txt"
    script.write_text("\n".join(lines) + "\n")
    return contract, script, expected


@pytest.fixture
def add_twins():
    """``add_twins(a, b, tasks, world, props=())``: each task's NPC added to the groups ``a`` and ``b``
    (the same ids), with a body in ``world`` among ``props``; returns ``(bodies, state)``, each NPC's
    body and its (x, y, z, yaw, touched) to begin."""
    return _add_twins


def _add_twins(a, b, tasks, world, props=()):
    from npc_sdk.sim_reference.body import AgentBody

    bodies, state = {}, {}
    for t in tasks:
        i = a.add(t.spawn, t.yaw, t.goal, route=t.route)
        assert b.add(t.spawn, t.yaw, t.goal, route=t.route) == i
        bodies[i] = AgentBody(world)
        bodies[i].reset(*t.spawn, t.yaw)
        if props:
            bodies[i].set_obstacles(props)
        state[i] = (*t.spawn, t.yaw, False)
    return bodies, state
