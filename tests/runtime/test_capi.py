"""The C ABI: build the library, compile the example C host, and compare it with the Python runtime."""

from __future__ import annotations

import shlex
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from npc_sdk.cli import main
from npc_sdk.runtime import contract
from npc_sdk.runtime.group import NpcGroup
from npc_sdk.runtime.policy import OnnxPolicy

ROOT = Path(__file__).resolve().parents[2]
HEADER = "frame,id,command,decided,x,y,z,yaw,anim_state"
"""The first line of the example host's CSV."""


@pytest.fixture(scope="module")
def policy_path(tiny_exports):
    return tiny_exports["base"][1]


@pytest.fixture(scope="module")
def guided_path(tiny_exports):
    return tiny_exports["guided"][1]


def _env(capi: Path) -> dict[str, str]:
    """The environment after sourcing ``npc_sdk_env.sh`` in a shell, as a host's launcher does."""
    script = shlex.quote(str(capi / "npc_sdk_env.sh"))
    out = subprocess.run(["bash", "-c", f". {script} && env -0"], capture_output=True, check=True, timeout=30)
    return dict(item.split("=", 1) for item in out.stdout.decode().split("\0") if "=" in item)


def _python_reference(policy: Path, n: int, frames: int, with_blocks: bool = False):
    """The example's loop, in Python: the same synthetic sensors and crate, the same runtime; with
    ``with_blocks``, also the blocks it answered."""
    group = NpcGroup(OnnxPolicy(policy), greedy=True, seed=0)
    ids = [group.add((2.0 + i, 3.0, 0.0), 0.3 * i, (8.0, 5.0 + i, 0.0)) for i in range(n)]
    if group.route_guided:
        for i in ids:
            group.set_route(i, [(2.0 + i, 3.0, 0.0), (5.0, 3.0, 0.0), (8.0, 5.0 + i, 0.2)], [0, 0, 1])
    pos = {i: (2.0 + i, 3.0, 0.0) for i in ids}
    touched = dict.fromkeys(ids, False)
    lines, blocks = [], []
    p = np.arange(900)
    for f in range(frames):
        due = group.decision_due()
        sensors = {}
        for i in ids:
            img = np.where(p < 450, np.where((p // 30 + f // 6 + i) % 3 == 0, 2, 0), 1).astype(np.uint8)
            sensors[i] = {
                "position": pos[i],
                "support_height": 0.0,
                "touch_wall": touched[i],
                "visual": img.reshape(30, 30) if due else None,
            }
        out = group.update(1 / 60, sensors)
        for i in ids:
            c = out[i].controller
            pos[i] = (c.x, c.y, c.z)
            if pos[i][0] > 4.2 and abs(pos[i][1] - 3.0) < 1.0:  # the example's crate
                pos[i], touched[i] = (4.2, pos[i][1], pos[i][2]), True
            if group.route_guided and out[i].decided and out[i].blocked:
                x, y, z = pos[i]
                where = ", ".join(f"{v:.3f}" for v in out[i].blocked_at)
                blocks.append(f"frame {f}: NPC {i} blocked at ({where})")
                group.set_route(i, [(x, y, z), (x, 5.0, 0.0), (8.0, 5.0 + i, 0.2)], [0, 0, 1])
            lines.append(
                f"{f},{i},{out[i].command},{int(out[i].decided)},{c.x:.9f},{c.y:.9f},{c.z:.9f},"
                f"{c.yaw:.9f},{c.anim_state}"
            )
    return (lines, blocks) if with_blocks else lines


@pytest.fixture(scope="module", params=["native", "python"])
def built(request, tmp_path_factory):
    """The library (the native core, or the build that embeds Python) and the example host, built once."""
    root = tmp_path_factory.mktemp(f"capi-build-{request.param}")
    capi = root / "capi with space"  # the env script quotes its paths
    args = ["build-capi", "-o", str(capi)] + (["--python"] if request.param == "python" else [])
    assert main(args) == 0
    assert (capi / "libnpc_sdk.so").exists() and (capi / "npc_sdk.h").exists()
    host = root / "c_host"
    shutil.copytree(ROOT / "examples" / "c_host", host)
    (root / "capi").symlink_to(capi)  # make cannot take a path with a space
    subprocess.run(["make", "-s", f"CAPI={root / 'capi'}"], cwd=host, check=True, timeout=120)
    return capi, host, request.param


def _run_host(built, policy: Path, n: int, frames: int, **env) -> subprocess.CompletedProcess:
    capi, host, _ = built
    return subprocess.run(
        [str(host / "c_host"), str(policy), str(n), str(frames)],
        cwd=host,
        env={**_env(capi), **env},
        capture_output=True,
        text=True,
        timeout=300,
    )


# What each build says of the same bad calls (the Python runtime's messages, or the native core's).
MESSAGES = {
    "python": {
        "route": "bad route rejected: route waypoint 1 is (nan, 1.0, 0.0), expected finite numbers",
        "guidance": "no route guidance: NPC 0: the policy",
        "dt": "bad dt rejected: dt is -1.0, expected seconds in (0, 1]",
    },
    "native": {
        "route": "bad route rejected: npc_set_route: route waypoint 1 is not finite",
        "guidance": "no route guidance: NPC 0: the policy is not route-guided; it takes no route",
        "dt": "bad dt rejected: dt is -1, expected seconds in (0, 1]",
    },
}


def test_c_host_follows_routes_like_the_python_runtime(built, guided_path):
    n, frames = 3, 40
    run = _run_host(built, guided_path, n, frames)
    assert run.returncode == 0, run.stderr
    assert "no route guidance" not in run.stderr
    assert MESSAGES[built[2]]["route"] in run.stderr
    assert run.stdout.splitlines() == [HEADER, *_python_reference(guided_path, n, frames)]
    group_status = [line for line in run.stderr.splitlines() if line.startswith("route of NPC")]
    assert len(group_status) == n and all("off_route 0" in line for line in group_status)


def test_c_host_answers_blocked_like_the_python_runtime(built, guided_path):
    """Held at the crate, an NPC is blocked on its route; the host's new route around it, in C and in
    Python, gives the same frames."""
    n, frames = 2, 420
    run = _run_host(built, guided_path, n, frames)
    assert run.returncode == 0, run.stderr
    lines, blocks = _python_reference(guided_path, n, frames, with_blocks=True)
    assert run.stdout.splitlines() == [HEADER, *lines]
    said = [line.split(": a route")[0] for line in run.stderr.splitlines() if " blocked at " in line]
    assert said == blocks and len(blocks) >= 1


def test_c_host_matches_the_python_runtime(built, policy_path):
    n, frames = 3, 40
    run = _run_host(built, policy_path, n, frames)
    assert run.returncode == 0, run.stderr
    assert f"npc-sdk 0.1.0, contract {contract.CONTRACT_VERSION}" in run.stderr
    assert MESSAGES[built[2]]["guidance"] in run.stderr
    assert MESSAGES[built[2]]["dt"] in run.stderr
    assert "NULL pointers, unknown ids and wrong sizes rejected" in run.stderr
    header, *got = run.stdout.splitlines()
    assert header == HEADER and len(got) == n * frames
    assert got == _python_reference(policy_path, n, frames)
    # Staggered: NPC k decides at once, then ceil(6 - 60 * phase_k) frames later and every 6 frames
    # (phases 0, 0.0618 and 0.0236 s).
    rows = [ln.split(",") for ln in got]
    decided = {k: [int(r[0]) for r in rows if r[1] == str(k) and r[3] == "1"] for k in range(n)}
    assert decided == {
        0: list(range(0, frames, 6)),
        1: [0, *range(3, frames, 6)],
        2: [0, *range(5, frames, 6)],
    }


def test_native_host_runs_128_npcs_without_python(built):
    """The shipped policy drives 128 NPCs through the native core and onnxruntime's C library; neither
    the host nor the library links Python, and no Python library is loaded while it runs."""
    from npc_sdk.policies import policy_path as shipped

    capi, host, kind = built
    if kind != "native":
        return  # the other build embeds Python by design
    for binary in (host / "c_host", capi / "libnpc_sdk.so"):
        ldd = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, check=True).stdout
        assert "python" not in ldd.lower() and "libc.so" in ldd
    run = _run_host(built, shipped(), 128, 30, LD_DEBUG="libs")
    assert run.returncode == 0, run.stderr[-2000:]
    header, *rows = run.stdout.splitlines()
    assert header == HEADER and len(rows) == 128 * 30
    loaded = [
        Path(line.split("calling init:")[1].strip()).name
        for line in run.stderr.splitlines()
        if "calling init:" in line
    ]
    assert any(name.startswith("libonnxruntime") for name in loaded)
    assert not any(name.startswith("libpython") for name in loaded), loaded
    assert len({line.split(",")[2] for line in rows}) >= 3  # the policy's commands vary


def test_c_abi_errors_from_python(tmp_path, policy_path):
    """The extern functions' error handling, called through cffi from Python (no compiler needed)."""
    import cffi

    from npc_sdk.runtime import capi

    ffi = cffi.FFI()
    types, funcs = capi._declarations()
    ffi.cdef(types)
    assert "npc_update" in funcs and "npc_last_error" in funcs
    wrapped = capi._guard(lambda: (_ for _ in ()).throw(ValueError("boom")))
    assert wrapped() == capi.NPC_ERR_INTERNAL and "ValueError: boom" in capi._errors.message
    from npc_sdk.errors import ContractError, InputError

    assert capi._guard(lambda: (_ for _ in ()).throw(InputError("bad")))() == capi.NPC_ERR_RANGE
    assert capi._guard(lambda: (_ for _ in ()).throw(ContractError("old")))() == capi.NPC_ERR_CONTRACT


@pytest.fixture(scope="module")
def windows_host(tmp_path_factory):
    """`npc-sdk build-capi --windows` and the example host cross-built against it with mingw-w64."""
    from npc_sdk.native.windows import toolchain

    cc, _ = toolchain()  # a clear error naming the packages to install when they are missing
    capi = tmp_path_factory.mktemp("capi-windows")
    assert main(["build-capi", "--windows", "-o", str(capi)]) == 0
    assert {p.name for p in capi.iterdir()} >= {
        "npc_sdk.dll",
        "libnpc_sdk.dll.a",
        "npc_sdk.h",
        "onnxruntime.dll",
    }
    args = [cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{capi}", "-o", str(capi / "c_host.exe"),
            str(ROOT / "examples" / "c_host" / "main.c"), f"-L{capi}", "-lnpc_sdk"]  # fmt: skip
    subprocess.run(args, check=True, timeout=120)
    return capi


@pytest.mark.parametrize("which", ["base", "guided"])
def test_the_windows_host_on_onnxruntime_dll_matches_the_python_runtime(windows_host, tiny_exports, which):
    """The example host as a Windows program under wine64: npc_sdk.dll runs the model in
    onnxruntime.dll (the win_amd64 wheel's) and gives the Python runtime's frames."""
    from npc_sdk.native.windows import windows_path, wine

    policy = tiny_exports[which][1]
    for suffix in (".onnx", ".npc.json"):
        shutil.copy2(policy.with_suffix("").with_suffix(suffix) if suffix == ".onnx" else
                     policy.with_name(policy.stem + suffix), windows_host / f"{which}{suffix}")  # fmt: skip
    n, frames = 3, 40
    run = wine([str(windows_host / "c_host.exe"), f"{which}.onnx", str(n), str(frames)], windows_host)
    assert run.returncode == 0, run.stdout[-1000:] + run.stderr[-2000:]
    got = [line.rstrip("\r") for line in run.stdout.splitlines()]
    assert got == [HEADER, *_python_reference(policy, n, frames)]
    assert windows_path(windows_host).startswith("Z:\\")


def test_a_c_host_that_leaves_the_sensing_to_the_core_equals_the_python_group(tmp_path):
    """examples/c_host/sensed.c on the native build: the artist house imported from glTF, four NPCs and
    the props of their tasks; it gives positions only, and prints what the Python group sensing
    through the same level file (NpcGroup.sense_in) answers, line for line."""
    from npc_sdk.policies import policy_path
    from npc_sdk.runtime.native_level import NativeLevel
    from npc_sdk.sim_reference.env import NavEnv
    from npc_sdk.sim_reference.level_file import write_level

    capi = tmp_path / "capi"
    assert main(["build-capi", "-o", str(capi)]) == 0
    host = tmp_path / "c_host"
    shutil.copytree(ROOT / "examples" / "c_host", host)
    subprocess.run(["make", "-s", "sensed", f"CAPI={capi}"], cwd=host, check=True, timeout=120)
    env = NavEnv(str(ROOT / "examples" / "levels" / "artist_house.json"), route=True, route_props=2)
    npcs, boxes = [], []
    for k in range(4):
        env.reset(seed=k, options={"difficulty": "easy"})
        npcs.append((*env.task.spawn, env.task.yaw, *env.task.goal))
        boxes.extend(o.row for o in env.task.obstacles)
    tasks = tmp_path / "tasks.txt"
    tasks.write_text("".join(f"npc {' '.join(repr(float(v)) for v in t)}\n" for t in npcs)
                     + "".join(f"box {' '.join(repr(float(v)) for v in b)}\n" for b in boxes))  # fmt: skip
    level_path = write_level(env.world, tmp_path / "house.npclevel")
    frames = 300
    run = subprocess.run(
        [str(host / "sensed"), str(policy_path()), str(level_path), str(tasks), str(frames)],
        env=_env(capi), capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "unbound: npc_update_sensed: the group senses in no level" in run.stderr
    group = NpcGroup(OnnxPolicy(policy_path()), greedy=True, seed=0)
    ids = [group.add(t[:3], t[3], t[4:]) for t in npcs]
    group.sense_in(NativeLevel(level_path), np.array(boxes, np.float64))
    pos = {i: t[:3] for i, t in zip(ids, npcs, strict=True)}
    lines = [HEADER]
    for f in range(frames):
        out = group.update(1 / 60, {i: {"position": pos[i]} for i in ids})
        for i in ids:
            c = out[i].controller
            pos[i] = (c.x, c.y, c.z)
            lines.append(f"{f},{i},{out[i].command},{int(out[i].decided)},{c.x:.9f},{c.y:.9f},{c.z:.9f},"
                         f"{c.yaw:.9f},{c.anim_state}")  # fmt: skip
    assert run.stdout.splitlines() == lines
    moved = [np.hypot(pos[i][0] - t[0], pos[i][1] - t[1]) for i, t in zip(ids, npcs, strict=True)]
    assert max(moved) > 2.0
