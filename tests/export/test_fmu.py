"""The controller FMU: fmpy validates it, and it reproduces the in-process controller exactly."""

from __future__ import annotations

import json
import math
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from npc_sdk.cli import main
from npc_sdk.errors import NpcSdkError
from npc_sdk.export.fmu import build_fmu
from npc_sdk.export.fmu_native import MODEL_IDENTIFIER, build_native_fmu
from npc_sdk.runtime.controller import CharacterController, ControllerParams

OUTPUTS = (
    "x",
    "y",
    "z",
    "yaw",
    "vx",
    "vy",
    "vz",
    "height",
    "grounded",
    "anim_state",
    "anim_time",
    "accepted_command",
)


@pytest.fixture(scope="module", params=["python", "native"])
def fmu(request, tmp_path_factory):
    """The pythonfmu FMU and the native core's (``export-fmu --native``): every test runs on both."""
    build = build_native_fmu if request.param == "native" else build_fmu
    return str(build(tmp_path_factory.mktemp(f"fmu-{request.param}") / "controller.fmu"))


def _native(fmu) -> bool:
    return read_model_description(fmu).coSimulation.modelIdentifier == MODEL_IDENTIFIER


def test_validates_and_describes_every_variable(fmu):
    assert validate_fmu(fmu) == []
    md = read_model_description(fmu)
    v = {x.name: x for x in md.modelVariables}
    assert v["command"].causality == "input" and v["command"].type == "Integer"
    assert v["ground_height"].causality == "input" and v["ground_height"].unit == "m"
    for name in OUTPUTS:
        assert v[name].causality == "output", name
    from dataclasses import fields

    for f in fields(ControllerParams):
        assert v[f.name].causality == "parameter" and v[f.name].unit == f.metadata["unit"], f.name
        assert float(v[f.name].start) == pytest.approx(f.default)
    names = zipfile.ZipFile(fmu).namelist()
    if _native(fmu):
        assert "resources/contract.json" in names and f"binaries/linux64/{MODEL_IDENTIFIER}.so" in names
        assert "sources/npc_fmu.c" in names and "sources/fmu_variables.h" in names
        assert not read_model_description(fmu).coSimulation.needsExecutionTool
    else:
        assert (
            "resources/anim_graph.json" in names and "resources/_npc_sdk_fmu/runtime/controller.py" in names
        )


def _schedule_input(schedule):
    rows = []
    for i, (t, c, g) in enumerate(schedule):
        if i:
            rows.append((t, schedule[i - 1][1], schedule[i - 1][2]))  # the left limit: a step, not a ramp
        rows.append((t, c, g))
    return np.array(rows, dtype=[("time", float), ("command", np.int32), ("ground_height", float)])


def _reference(schedule, stop, dt, params=None):
    ctl = CharacterController(params)
    out = []
    for k in range(round(stop / dt)):
        t = k * dt
        c, g = next((c, g) for ts, c, g in reversed(schedule) if ts <= t + 1e-12)
        o = ctl.step(c, g, dt)
        out.append(
            [
                o.x,
                o.y,
                o.z,
                o.yaw,
                o.vx,
                o.vy,
                o.vz,
                o.height,
                int(o.grounded),
                o.anim_state,
                o.anim_time,
                o.accepted_command,
            ]
        )
    return np.array(out)


SCHEDULES = {
    "walk-jump-turn": [(0.0, 0, 0.0), (0.6, 4, 0.0), (1.6, 2, 0.0), (2.2, 0, 0.0)],
    "jump-forward": [(0.0, 5, 0.0), (1.0, 0, 0.0), (1.4, 5, 0.0)],
    "ground-steps": [
        (0.0, 0, 0.0),
        (0.5, 0, 0.25),
        (1.0, 4, 0.25),
        (1.9, 0, 0.5),
        (2.5, 0, -1.5),
        (3.0, -1, -1.5),
    ],
}


@pytest.mark.parametrize("name", sorted(SCHEDULES))
@pytest.mark.parametrize("dt", [0.02, 0.01])
def test_reproduces_the_in_process_controller(fmu, name, dt):
    schedule = SCHEDULES[name]
    stop = 3.5
    r = simulate_fmu(
        fmu,
        stop_time=stop,
        step_size=dt,
        output_interval=dt,
        input=_schedule_input(schedule),
        output=list(OUTPUTS),
    )
    got = np.array([[row[k] for k in OUTPUTS] for row in r[1:]], float)
    ref = _reference(schedule, stop, dt)
    assert got.shape == ref.shape
    assert np.abs(got - ref).max() <= 1e-9
    if name != "ground-steps":
        assert got[:, 2].max() > 0.4  # the jumps happened


WALK = [(0.0, 0, 0.0), (5.0, 0, 0.0)]


def test_baked_parameters_and_start_values(tmp_path):
    out = build_fmu(tmp_path / "fast.fmu", params={"walk_speed": 2.0})
    r = simulate_fmu(
        str(out),
        stop_time=1.0,
        step_size=0.02,
        output_interval=0.02,
        input=_schedule_input(WALK),
        output=["x"],
    )
    assert r[-1]["x"] == pytest.approx(_reference(WALK, 1.0, 0.02, ControllerParams(walk_speed=2.0))[-1, 0])
    r = simulate_fmu(
        str(out),
        stop_time=1.0,
        step_size=0.02,
        output_interval=0.02,
        input=_schedule_input(WALK),
        output=["x", "y"],
        start_values={"walk_speed": 1.0, "x0": 5.0, "yaw0": math.pi / 2},
    )
    assert r[-1]["x"] == pytest.approx(5.0) and r[-1]["y"] == pytest.approx(1.0 - 1.0 / 60, abs=0.02)


def _initializing(fmu, name: str):
    """An instance of ``fmu`` in its initialisation mode (parameters may be set), and the value
    references by name."""
    f = str(fmu)
    md = read_model_description(f)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ident = md.coSimulation.modelIdentifier
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(f), modelIdentifier=ident, instanceName=name)
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    return slave, vr


def _instance(fmu, name="a"):
    md = read_model_description(fmu)
    unzipdir = extract(fmu)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(
        guid=md.guid,
        unzipDirectory=unzipdir,
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName=name,
    )
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave, vr


def test_invalid_inputs_return_an_error_status_with_a_logged_message(fmu, capfd):
    slave, vr = _instance(fmu)
    slave.setInteger([vr["command"]], [0])
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    before = slave.getReal([vr["x"], vr["z"]])
    slave.setInteger([vr["command"]], [9])
    with pytest.raises(FMICallException) as e:
        slave.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)
    assert "status 2 (discard)" in str(e.value)  # the step is refused; the instance stays usable
    assert "input command is 9: expected -1..5" in capfd.readouterr().out
    assert slave.getReal([vr["x"], vr["z"]]) == before  # nothing moved
    slave.setInteger([vr["command"]], [0])
    slave.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)  # corrected: it goes on
    assert slave.getReal([vr["x"]])[0] > before[0]
    slave2, vr2 = _instance(fmu, "b")
    slave2.setReal([vr2["ground_height"]], [float("nan")])
    with pytest.raises(FMICallException):
        slave2.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.02)
    assert "input ground_height is nan" in capfd.readouterr().out
    slave2.setReal([vr2["ground_height"]], [1e308])  # finite, but beyond the runtime's 1e6 m
    with pytest.raises(FMICallException):
        slave2.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.02)
    assert "input ground_height is 1e+308: expected a finite height within 1e6 m" in capfd.readouterr().out
    for s in (slave, slave2):
        s.terminate()
        s.freeInstance()


def test_loaded_twice_in_one_process(fmu):
    """pythonfmu's known weakness: two loads share one interpreter and module cache. Sequential loads and
    two instances side by side both work with pythonfmu 0.7 and fmpy 0.3 (spec/fmu.md)."""
    inp = _schedule_input(SCHEDULES["jump-forward"])
    a = simulate_fmu(fmu, stop_time=2.0, step_size=0.02, output_interval=0.02, input=inp, output=["x", "z"])
    b = simulate_fmu(fmu, stop_time=2.0, step_size=0.02, output_interval=0.02, input=inp, output=["x", "z"])
    assert np.array_equal(a, b)
    one, vr = _instance(fmu, "one")
    two, _ = _instance(fmu, "two")
    one.setInteger([vr["command"]], [0])
    two.setInteger([vr["command"]], [2])
    for k in range(30):
        one.doStep(currentCommunicationPoint=k * 0.02, communicationStepSize=0.02)
        two.doStep(currentCommunicationPoint=k * 0.02, communicationStepSize=0.02)
    x1, yaw1 = one.getReal([vr["x"], vr["yaw"]])
    x2, yaw2 = two.getReal([vr["x"], vr["yaw"]])
    assert x1 > 0.7 and yaw1 == 0.0  # walked
    assert x2 == 0.0 and yaw2 > 1.0  # turned: the instances keep separate state
    for s in (one, two):
        s.terminate()
        s.freeInstance()


def test_export_fmu_command(tmp_path, capsys, default_document):
    out = tmp_path / "c.fmu"
    default_document["states"][5]["events"][0]["time"] = 0.4  # an earlier take-off
    g = tmp_path / "graph.json"
    g.write_text(json.dumps(default_document))
    assert main(["export-fmu", "-o", str(out), "--anim-graph", str(g), "--param", "jump_height=0.8"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    z = zipfile.ZipFile(out)
    assert json.loads(z.read("resources/anim_graph.json"))["states"][5]["events"][0]["time"] == 0.4
    assert json.loads(z.read("resources/params.json"))["jump_height"] == 0.8
    assert main(["export-fmu", "-o", str(tmp_path / "x.fmu"), "--param", "gravity=-1"]) == 1
    assert "--param: $.gravity: is -1" in capsys.readouterr().err
    with pytest.raises(NpcSdkError, match=r"must end in \.fmu"):
        build_fmu(tmp_path / "c.zip")


def test_spec_variable_table_matches_the_fmu(fmu):
    from pathlib import Path

    text = (Path(__file__).resolve().parents[2] / "spec" / "fmu.md").read_text()
    rows = [line.split("|")[1:7] for line in text.splitlines() if line.startswith("| `")]
    table = [tuple(c.strip().strip("`") for c in row) for row in rows]
    md = read_model_description(fmu)
    expected = [
        (v.name, v.type, v.causality, v.variability, v.unit or "—", v.description) for v in md.modelVariables
    ]
    assert table == expected


def test_cosimulation_example_runs(tmp_path):
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "examples" / "fmu_cosim.py"
    spec = importlib.util.spec_from_file_location("fmu_cosim", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    out = tmp_path / "cosim.png"
    assert mod.main(["-o", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG"
    records = mod.cosimulate(str(build_fmu(tmp_path / "c.fmu")))
    zs = [r["z"] for r in records]
    assert max(zs) == pytest.approx(2.0)  # up the ramp onto the deck
    assert zs[-1] == 0.0 and any(r["state"] == "fall" for r in records)  # and off its edge
    assert all(r["z"] >= r["ground"] - 1e-12 for r in records)


def test_time_may_not_run_backwards_or_jump_and_the_default_experiment(fmu, capfd):
    md = read_model_description(fmu)
    assert md.defaultExperiment is not None
    assert float(md.defaultExperiment.stepSize) == pytest.approx(1 / 60)
    assert float(md.defaultExperiment.stopTime) == 10.0
    slave, vr = _instance(fmu, "clock")
    slave.setInteger([vr["command"]], [0])
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    before = slave.getReal([vr["x"]])
    for t in (0.0, 0.5, float("nan")):  # backwards, a jump, not a time
        with pytest.raises(FMICallException):
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=0.1)
        assert slave.getReal([vr["x"]]) == before  # refused: nothing moved
    assert "the time may not run backwards or jump" in capfd.readouterr().out
    slave.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)  # the right time: it goes on
    assert slave.getReal([vr["x"]])[0] > before[0]
    slave.terminate()
    slave.freeInstance()


def test_a_python_master_keeps_its_own_npc_sdk(fmu, tmp_path):
    """Loading the FMU in a Python master leaves the installed npc_sdk in sys.modules, before and after.

    The pythonfmu FMU's master ends with ``os._exit``: pythonfmu 0.7's binary can abort a Python
    master at interpreter exit, after all its work ("corrupted double-linked list", depending on the
    memory layout; spec/fmu.md). The native FMU's master exits normally, and must exit cleanly."""
    import subprocess
    import sys

    native = _native(fmu)
    ending = "" if native else "sys.stdout.flush()\nimport os\nos._exit(0)\n"
    code = f"""
import sys
from fmpy import simulate_fmu
for first in (False, True):
    if first:
        import npc_sdk.runtime.contract
    simulate_fmu({str(fmu)!r}, stop_time=0.2, step_size=0.02)
import npc_sdk
from npc_sdk.runtime.policy import OnnxPolicy
print(npc_sdk.__file__)
print(sorted(m for m in sys.modules if m.startswith("_npc_sdk_fmu"))[:1])
{ending}"""
    run = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert run.returncode == 0, run.stderr
    installed = Path(__file__).resolve().parents[2] / "npc_sdk" / "__init__.py"
    lines = run.stdout.strip().splitlines()
    assert Path(lines[-2]).resolve() == installed  # the installed package, not the FMU's copy
    assert lines[-1] == ("[]" if native else "['_npc_sdk_fmu']")  # the native FMU brings no Python modules
    with zipfile.ZipFile(fmu) as z:
        names = z.namelist()
    if not native:
        assert any("_npc_sdk_fmu/runtime/controller.py" in n for n in names)
    assert not any("/npc_sdk/" in n for n in names)


def test_native_fmu_has_no_python_and_equals_the_python_fmu(tmp_path):
    """The native FMU's binary links no Python, and on the same input signals its outputs equal the
    pythonfmu FMU's within 1e-9 (the same variables, value references and defaults)."""
    import subprocess

    native = build_native_fmu(tmp_path / "native.fmu", params={"jump_height": 0.7})
    python = build_fmu(tmp_path / "python.fmu", params={"jump_height": 0.7})
    unzipped = extract(str(native))
    ldd = subprocess.run(
        ["ldd", str(Path(unzipped) / "binaries" / "linux64" / f"{MODEL_IDENTIFIER}.so")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert "python" not in ldd.lower() and "libm.so" in ldd
    schedule = SCHEDULES["ground-steps"] + [(3.2, 5, -1.5)]
    runs = [
        simulate_fmu(str(f), stop_time=4.0, step_size=0.05, output_interval=0.05,
                     input=_schedule_input(schedule), output=list(OUTPUTS))
        for f in (native, python)
    ]  # fmt: skip
    a, b = (np.array([[row[k] for k in OUTPUTS] for row in r], float) for r in runs)
    assert a.shape == b.shape and np.abs(a - b).max() <= 1e-9
    assert a[:, 2].max() > 0.4  # it jumped
    md_native, md_python = read_model_description(str(native)), read_model_description(str(python))
    assert [(v.name, v.valueReference, v.start) for v in md_native.modelVariables] == [
        (v.name, v.valueReference, v.start) for v in md_python.modelVariables
    ]


def test_a_master_stops_at_the_last_good_step_after_a_refused_one(fmu):
    """FMI 2.0: after fmi2DoStep returned fmi2Discard the master asks fmi2GetBooleanStatus(fmi2Terminated);
    both FMUs answer true, so fmpy ends the result at the last good step instead of raising."""
    inp = np.array(
        [(0.0, 0, 0.0), (0.5, 9, 0.0)],
        dtype=[("time", np.float64), ("command", np.int32), ("ground_height", np.float64)],
    )
    r = simulate_fmu(fmu, stop_time=1.0, step_size=0.1, output_interval=0.1, input=inp, output=["x"])
    assert r["time"][-1] == pytest.approx(0.5)  # the step from 0.5 (command 9) was refused
    assert r["x"][-1] == pytest.approx(1.4 * 0.5, abs=0.05)  # walked forward until then


def test_python_fmu_bad_parameters_refuse_every_step(tmp_path, capfd):
    """pythonfmu makes an exception at initialisation fatal; the Python FMU logs the bad parameter
    instead and refuses each step with it (fmi2Discard), so the instance stays usable."""
    slave, vr = _initializing(build_fmu(tmp_path / "python.fmu"), "bad")
    slave.setReal([vr["gravity"]], [-1.0])
    slave.exitInitializationMode()  # not fatal
    assert "$.gravity: is -1.0 (expected a number in (0, 100] m/s^2)" in capfd.readouterr().out
    for t in (0.0, 0.0):  # every step is refused with the reason, and the instance stays usable
        with pytest.raises(FMICallException, match="status 2"):  # fmi2Discard
            slave.doStep(currentCommunicationPoint=t, communicationStepSize=0.1)
        out = capfd.readouterr().out
        assert "bad parameters:" in out and "$.gravity: is -1.0" in out
    slave.terminate()
    slave.freeInstance()


def test_native_fmu_bad_parameters_fail_initialization(tmp_path, capfd):
    native = str(build_native_fmu(tmp_path / "native.fmu"))
    md = read_model_description(native)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(native), modelIdentifier=MODEL_IDENTIFIER,
                      instanceName="bad")  # fmt: skip
    slave.instantiate(loggingOn=True)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["gravity"]], [-1.0])
    with pytest.raises(FMICallException, match="status 3"):  # fmi2Error
        slave.exitInitializationMode()
    assert "bad parameters: parameter gravity is -1, expected a number in (0, 100]" in capfd.readouterr().out
    slave.setReal([vr["gravity"], vr["x0"]], [9.81, 1e300])  # finite, but beyond the runtime's 1e6 m
    with pytest.raises(FMICallException, match="status 3"):
        slave.exitInitializationMode()
    assert "the initial pose is not finite or lies beyond 1e6" in capfd.readouterr().out
    slave.setReal([vr["x0"]], [0.0])
    slave.exitInitializationMode()  # corrected: it goes on
    with pytest.raises(FMICallException):
        slave.setReal([vr["walk_speed"]], [2.0])  # fixed after initialization
    with pytest.raises(FMICallException):
        slave.setReal([vr["x"]], [1.0])  # an output
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    slave.terminate()
    slave.freeInstance()


def test_the_native_fmus_win64_binary_under_wine_steps_as_its_linux64_binary(tmp_path):
    """`export-fmu --native --win64`: the Windows x64 binary, driven by a minimal FMI master under
    wine64, gives the same outputs as the Linux binary under the same master, and the in-process
    controller's (within 1e-9)."""
    import subprocess

    from npc_sdk.export.fmu_native import _fmi_headers
    from npc_sdk.native import source_dir
    from npc_sdk.native.windows import toolchain, windows_path, wine

    cc, _ = toolchain()  # a clear error naming the packages to install when they are missing
    fmu = tmp_path / "ctl.fmu"
    assert main(["export-fmu", "--native", "--win64", "-o", str(fmu)]) == 0
    root = Path(extract(str(fmu), str(tmp_path / "unzipped")))
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = ["x", "y", "z", "yaw", "vx", "vy", "vz", "height", "anim_time"]
    rows, py = [], CharacterController()
    for k in range(240):
        command, ground, h = (k // 20) % 7 - 1, (0.0, 0.25)[k // 120], (1 / 60, 0.05, 0.1)[k % 3]
        rows.append(f"{command} {ground!r} {h!r}")
        o = py.step(command, ground, h)
    schedule = tmp_path / "schedule.txt"
    schedule.write_text("\n".join(rows) + "\n")
    build = tmp_path / "build"
    build.mkdir()
    make = [
        "make",
        "-s",
        "-C",
        str(source_dir()),
        f"O={build}",
        f"FMI_INCLUDE={_fmi_headers()}",
        f"WINCC={cc}",
    ]
    subprocess.run([*make, str(build / "fmu_master"), str(build / "win64" / "fmu_master.exe")], check=True)
    tail = [str(vr["command"]), str(vr["ground_height"]), *(str(vr[n]) for n in outs)]
    resources = root / "resources"
    linux = subprocess.run(
        [str(build / "fmu_master"), str(root / "binaries" / "linux64" / f"{MODEL_IDENTIFIER}.so"), md.guid,
         resources.as_uri(), str(schedule), *tail], capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert linux.returncode == 0, linux.stderr
    uri = "file:///" + windows_path(resources).replace("\\", "/")
    dll = windows_path(root / "binaries" / "win64" / f"{MODEL_IDENTIFIER}.dll")
    win = wine(
        [str(build / "win64" / "fmu_master.exe"), dll, md.guid, uri, windows_path(schedule), *tail], tmp_path
    )
    assert win.returncode == 0, win.stdout[-500:] + win.stderr[-2000:]
    got = [line.rstrip("\r") for line in win.stdout.splitlines()]
    assert len(got) == 241 and got == linux.stdout.splitlines()
    last = [float(v) for v in got[-1].split()]
    assert last == pytest.approx([o.x, o.y, o.z, o.yaw, o.vx, o.vy, o.vz, o.height, o.anim_time], abs=1e-9)


def test_python_fmu_refuses_an_initial_pose_beyond_1e6_m(tmp_path, capfd):
    """x0 = 1e300 is finite but beyond the runtime's 1e6 m: logged at initialisation, every step refused."""
    slave, vr = _initializing(build_fmu(tmp_path / "python.fmu"), "far")
    slave.setReal([vr["x0"]], [1e300])
    slave.exitInitializationMode()
    assert "parameter x0 is 1e+300, expected a finite number within 1e6" in capfd.readouterr().out
    with pytest.raises(FMICallException, match="status 2"):
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    slave.terminate()
    slave.freeInstance()


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda s, vr: s.setReal([999], [1.0]), "value reference 999 is (no variable|not a Real)"),
        (lambda s, vr: s.setInteger([vr["ground_height"]], [1]), "not an Integer"),
        (lambda s, vr: s.setReal([vr["x"]], [5.0]), "(x .value reference \\d+. is an output|not a Real)"),
        (lambda s, vr: s.setReal([vr["gravity"]], [3.0]), "fixed"),
    ],
    ids=["unknown", "wrong-type", "output", "fixed-after-init"],
)
def test_a_bad_set_call_is_an_error_not_fatal_and_changes_nothing(fmu, call, message, capfd):
    """A bad fmi2Set* call (unknown reference, another type, an output, a fixed parameter after
    initialisation) takes nothing and is an error, not fmi2Fatal: the native FMU returns fmi2Error;
    the Python FMU (pythonfmu makes any exception fatal) logs it at status error and refuses every
    later step with it. Either way fmi2Reset brings the instance back, and other instances go on."""
    slave, vr = _instance(fmu, "bad-call")
    other, vr2 = _instance(fmu, "other")
    before = slave.getReal([vr["x"], vr["gravity"]])
    if _native(fmu):
        with pytest.raises(FMICallException, match="status 3"):  # fmi2Error
            call(slave, vr)
    else:
        call(slave, vr)  # the call returns; its error is logged and kept
        with pytest.raises(FMICallException, match="status 2"):  # every step refused (fmi2Discard)
            slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
    out = capfd.readouterr().out
    assert re.search(message, out), out
    assert slave.getReal([vr["x"], vr["gravity"]]) == before  # the call took nothing
    other.setInteger([vr2["command"]], [0])
    other.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)  # not fatal for the others
    assert other.getReal([vr2["x"]])[0] > 0
    slave.reset()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.setInteger([vr["command"]], [0])
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)  # usable again after reset
    assert slave.getReal([vr["x"]])[0] > before[0]
    for s in (slave, other):
        s.terminate()
        s.freeInstance()
