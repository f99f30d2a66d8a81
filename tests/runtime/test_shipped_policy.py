"""The route-guided policy that ships inside the package plays right after install."""

from __future__ import annotations

import json

import numpy as np
import pytest

from npc_sdk.errors import ContractError
from npc_sdk.policies import DEFAULT_POLICY, policy_path, resolve_policy
from npc_sdk.runtime import NpcGroup, OnnxPolicy, Route
from npc_sdk.runtime.contract import CONTRACT_VERSION, linear_size


def test_the_shipped_policy_is_route_guided_and_carries_its_contract():
    path = policy_path()
    assert path.name == f"{DEFAULT_POLICY}.onnx" and path.stat().st_size < 20 * 2**20
    policy = OnnxPolicy(path)
    c = policy.contract
    assert c.route is not None and c.linear_size == linear_size(True, True)
    assert c.version.split(".")[0] == CONTRACT_VERSION.split(".")[0]
    training = c.json("training")
    assert training["preset"] == "guided" and training["scene"] == "city"
    side = json.loads(path.with_name(path.stem + ".npc.json").read_text())
    assert side["route"]["lookahead"] == c.route.lookahead
    q = OnnxPolicy(policy_path(int8=True))
    assert q.contract.metadata == c.metadata
    with pytest.raises(ContractError, match=r"no shipped policy 'nothing\.onnx'"):
        policy_path("nothing")
    # On a command line (npc-sdk play): a file that exists, or a shipped policy's name.
    assert resolve_policy("guided.onnx") == resolve_policy("guided") == path
    assert resolve_policy("guided.int8.onnx") == policy_path(int8=True)
    assert resolve_policy(str(readme_path := path.with_name("README.md"))) == readme_path
    with pytest.raises(ContractError, match=r"nothing\.onnx: no such file, and .*no shipped policy"):
        resolve_policy("nothing.onnx")
    readme = path.with_name("README.md").read_text()
    assert "npc-sdk train --preset guided" in readme and "npc-sdk eval" in readme


def test_a_group_from_the_default_policy_follows_a_route():
    group = NpcGroup.from_default_policy(seed=1)
    assert group.route_guided and not group.greedy
    npc = group.add((5.0, 5.0, 0.0), 0.0, (15.0, 5.0, 0.0), route=Route([(5, 5, 0), (15, 5, 0)]))
    img = np.ones((30, 30), np.uint8)
    img[:15] = 0  # sky above, open ground below
    pos = (5.0, 5.0, 0.0)
    commands = []
    for _ in range(120):
        s = {"position": pos, "support_height": 0.0}
        if group.decision_due():
            s["visual"] = img
        out = group.update(1 / 60, {npc: s})[npc]
        if out.decided:
            commands.append(out.command)
        c = out.controller
        pos = (c.x, c.y, c.z)
    assert len(commands) == 20
    assert pos[0] > 5.5  # it walked along its route, towards the goal
    assert not out.off_route and out.route_progress > 0.0


def test_typed_sensors_equal_the_dict():
    """NpcSensors, the typed record beside the dict: two groups fed the same frames, one with
    records and one with dicts, decide and move the same; a wrong type is refused by name."""
    from npc_sdk.errors import InputError
    from npc_sdk.runtime import NpcSensors

    a, b = NpcGroup.from_default_policy(seed=4), NpcGroup.from_default_policy(seed=4)
    for g in (a, b):
        g.add((5.0, 5.0, 0.0), 0.0, (15.0, 5.0, 0.0), route=Route([(5, 5, 0), (15, 5, 0)]))
    img = np.ones((30, 30), np.uint8)
    img[:15] = 0
    pos = (5.0, 5.0, 0.0)
    for k in range(24):
        due = a.decision_due()
        record = NpcSensors(pos, 0.0, touch_wall=k == 3, velocity=None, visual=img if due else None)
        oa = a.update(1 / 60, {0: record})[0]
        ob = b.update(1 / 60, {0: record.as_dict()})[0]
        assert (oa.command, oa.controller) == (ob.command, ob.controller)
        pos = (oa.controller.x, oa.controller.y, oa.controller.z)
    with pytest.raises(InputError, match="NPC 0 sensors are list, expected an NpcSensors or a mapping"):
        a.update(1 / 60, {0: [pos, 0.0]})


def test_the_compact_policy_ships_beside_it_with_the_same_contract_at_an_eighth_of_the_cost():
    """guided-small.onnx, distilled from guided.onnx (npc-sdk distill): the same observation,
    commands, controller, animation graph and route metadata, a network of about a twelfth of the
    operations; its card in the README says how it was made."""
    big, small = OnnxPolicy(policy_path()), OnnxPolicy(policy_path("guided-small"))
    same = ("observation", "object_codes", "frame_stack", "commands", "decision_interval")
    same += ("controller_params", "anim_graph", "route")
    for key in same:
        assert small.contract.metadata[key] == big.contract.metadata[key], key
    cost = small.contract.json("cost")
    assert cost["parameters"] < 100_000 and cost["flops"] * 8 < 19_984_856  # the teacher's, model_cost
    assert OnnxPolicy(policy_path("guided-small", int8=True)).contract.metadata == small.contract.metadata
    readme = policy_path().with_name("README.md").read_text()
    assert "npc-sdk distill npc_sdk/policies/guided.onnx" in readme and "guided-small.onnx" in readme
    recipe = json.loads(policy_path().with_name("guided-small-distill.json").read_text())
    assert recipe["teacher"] == "npc_sdk/policies/guided.onnx" and recipe["encoder"] == "compact"
