"""spec/ and the code hold the same contract: every table in the spec is checked against its constant."""

from __future__ import annotations

import json
import math
import re
from dataclasses import fields
from fractions import Fraction
from pathlib import Path

import pytest

from npc_sdk.anim_graph import default_graph
from npc_sdk.anim_graph.document import COMMAND_NAMES, VZ_EPSILON
from npc_sdk.runtime import contract
from npc_sdk.runtime.controller import ControllerParams

SPEC = Path(__file__).resolve().parents[1] / "spec"


def table(page: str, first_header: str, after: str | None = None) -> list[dict[str, str]]:
    """The rows of the Markdown table in spec/``page`` whose first header cell is ``first_header``
    (the first one after the line ``after``, when given)."""
    lines = (SPEC / page).read_text(encoding="utf-8").splitlines()
    if after is not None:
        lines = lines[lines.index(after) :]
    for i, line in enumerate(lines):
        cells = _cells(line)
        if cells and cells[0] == first_header:
            header, rows = cells, []
            for row in lines[i + 2 :]:
                if not row.startswith("|"):
                    break
                rows.append(dict(zip(header, _cells(row), strict=True)))
            return rows
    raise AssertionError(f"spec/{page} has no table headed {first_header!r}")


def _cells(line: str) -> list[str]:
    if not line.startswith("|"):
        return []
    return [c.strip().strip("`") for c in line.strip().strip("|").split("|")]


def _num(text: str) -> float:
    return float(Fraction(text.replace("−", "-")))


def test_contract_version():
    (row,) = table("README.md", "version")
    assert row["value"] == contract.CONTRACT_VERSION
    assert re.fullmatch(r"\d+\.\d+\.\d+", contract.CONTRACT_VERSION)


def test_command_table():
    rows = table("commands.md", "code")
    assert len(rows) == contract.NUM_COMMANDS == 6
    for row, cmd in zip(rows, contract.COMMANDS, strict=True):
        assert int(row["code"]) == cmd.code
        assert row["name"] == cmd.name
        assert row["paper name"] == cmd.paper_name
        assert tuple(_num(row[k]) for k in ("fb", "lr", "ju", "jf")) == cmd.action_vector


def test_controller_parameter_table():
    rows = table("commands.md", "parameter")
    spec = {r["parameter"]: r for r in rows}
    code = {f.name: f for f in fields(ControllerParams)}
    assert list(spec) == list(code)
    for name, f in code.items():
        assert _num(spec[name]["default"]) == pytest.approx(f.default, rel=1e-12), name
        assert spec[name]["unit"] == f.metadata["unit"], name
        lo, hi = f.metadata["range"]
        assert spec[name]["range"] == f"({lo:g}, {hi:g}]", name


def test_linear_sensor_layout():
    rows = table("observation.md", "offset")
    fields_ = contract.linear_fields(animation_status=True)
    assert [r["field"] for r in rows] == [f.name for f in fields_]
    offset = 0
    for r, f in zip(rows, fields_, strict=True):
        assert int(r["offset"]) == offset, f.name
        assert int(r["size"]) == f.size, f.name
        assert r["symbol"] == f.symbol, f.name
        offset += f.size
    text = (SPEC / "observation.md").read_text(encoding="utf-8")
    assert contract.linear_size(True) == 19 and contract.linear_size(False) == 17
    assert (
        f"`F` is {contract.linear_size(True)} with the animation status and {contract.linear_size(False)}"
        in text
    )
    # VAR1's offsets as the spec lists them.
    var1 = re.findall(r"`(\w+)` \((\d+)(?:–(\d+))?\)", text.split("### Without the animation status", 1)[1])
    offset = 0
    for (name, lo, hi), f in zip(var1, contract.linear_fields(animation_status=False), strict=True):
        assert name == f.name and int(lo) == offset and int(hi or lo) == offset + f.size - 1
        offset += f.size
    dropped = [f.name for f in contract.LINEAR_FIELDS if f.animation_status]
    assert dropped == ["grounded", "height"]


def test_object_codes():
    rows = table("observation.md", "code")
    assert len(rows) == len(contract.OBJECT_CODES)
    for r, o in zip(rows, contract.OBJECT_CODES, strict=True):
        assert (int(r["code"]), r["name"]) == (o.code, o.name)
        assert _num(r["value"]) == pytest.approx(o.value)
        assert r["what the ray hit"] == o.description


@pytest.mark.parametrize("page", ["observation.md", "reward.md"])
def test_constants(page):
    rows = table(page, "constant")
    assert rows
    for r in rows:
        value = getattr(contract, r["constant"])
        assert _num(r["value"]) == pytest.approx(value, rel=1e-7), r["constant"]
    if page == "observation.md":
        assert pytest.approx(math.radians(90)) == contract.FIELD_OF_VIEW


def test_command_names_shared_by_anim_graph_and_schema():
    assert contract.COMMAND_CODES == COMMAND_NAMES
    schema = json.loads((SPEC / "anim_graph.schema.json").read_text())
    enum = schema["$defs"]["transition"]["properties"]["conditions"]["properties"]["command"]["items"]["enum"]
    assert set(enum) == set(COMMAND_NAMES)
    assert f"| ≤ {VZ_EPSILON} m/s is zero" in (SPEC / "anim_graph.md").read_text(encoding="utf-8")


def test_default_graph_table():
    rows = table("anim_graph.md", "id")
    g = default_graph()
    assert len(rows) == len(g.states)
    for r, s in zip(rows, g.states, strict=True):
        assert int(r["id"]) == g.state_index(s.name)
        assert (r["state"], r["clip"]) == (s.name, s.clip)
        assert float(r["duration (s)"]) == s.duration
        assert (r["loop"] == "yes") == s.loop
        assert float(r["locomotion"]) == s.locomotion
        assert (r["interruptible"] == "yes") == s.interruptible
        for e in s.events:
            if e.name == "jump_impulse":
                assert re.search(rf"jump_impulse`? at {e.time:g} ", r["events"]), r["events"]


def test_onnx_tensor_and_metadata_tables():
    rows = table("onnx.md", "name")
    names = [r["name"] for r in rows]
    assert names == list(contract.TensorNames.INPUTS_LSTM) + list(contract.TensorNames.OUTPUTS_LSTM)
    keys = [r["key"] for r in table("onnx.md", "key")]
    assert keys == list(contract.METADATA_KEYS) + list(contract.METADATA_OPTIONAL_KEYS)
    assert "(opset `ONNX_OPSET`)" in (SPEC / "onnx.md").read_text()


def test_c_abi_error_codes():
    from npc_sdk.runtime import capi

    header = (SPEC / "c_abi" / "npc_sdk.h").read_text()
    rows = table("c_abi.md", "code")
    for r in rows:
        assert f"#define {r['name']} {r['code']}" in header
        assert getattr(capi, r["name"]) == int(r["code"])


def test_route_fields_of_a_guided_frame():
    rows = table("observation.md", "offset", after="## Route-guided frames")
    fields_ = contract.ROUTE_FIELDS
    assert [r["field"] for r in rows] == [f.name for f in fields_]
    offset = contract.linear_size(True)
    for r, f in zip(rows, fields_, strict=True):
        assert int(r["offset"]) == offset == contract.linear_offsets(True, True)[f.name], f.name
        assert (int(r["size"]), r["symbol"]) == (f.size, f.symbol), f.name
        offset += f.size
    assert contract.linear_size(True, True) == offset == 35
    text = (SPEC / "observation.md").read_text(encoding="utf-8")
    assert f"appends {sum(f.size for f in fields_)} route fields" in text
    assert f"so `F` is {contract.linear_size(True, True)} for the `guided` preset" in text
    assert f"the route fields start at {contract.linear_size(False)} instead of" in text


def test_route_page_constants_and_link_kinds():
    rows = table("route.md", "constant")
    names = [r["constant"] for r in rows]
    code = {
        n
        for n in dir(contract)
        if n.startswith(("ROUTE_", "OFF_ROUTE_", "BLOCKED_", "STEP_RISE")) and n != "ROUTE_FIELDS"
    }
    assert len(names) == len(code) and set(names) == code
    for r in rows:
        assert _num(r["value"]) == getattr(contract, r["constant"]), r["constant"]
    kinds = table("route.md", "code")
    assert [(int(r["code"]), r["kind"]) for r in kinds] == list(enumerate(contract.LINK_KINDS))
    header = (SPEC / "c_abi" / "npc_sdk.h").read_text() + (
        SPEC.parent / "npc_sdk" / "native" / "include" / "npc_contract.h"
    ).read_text()
    for r in kinds:
        assert f"#define {r['C constant']} {r['code']}" in header
    runtime = (SPEC.parent / "npc_sdk" / "native" / "include" / "npc_contract.h").read_text()
    for name in ("BLOCKED_PROGRESS", "BLOCKED_SECONDS", "BLOCKED_AHEAD"):  # the native core's copy
        want = getattr(contract, name)
        got = re.search(rf"#define NPC_{name} (\S+)", runtime)
        assert got and float(got[1]) == want, name
