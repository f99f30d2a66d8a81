"""Windows x64: the native core cross-built with mingw-w64 and run under wine64 (Debian's
gcc-mingw-w64-x86-64-posix and wine64; .ci/run installs them). The golden vectors and the
controller's conformance script give what they give on Linux."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from npc_sdk.native import build
from npc_sdk.native.windows import build_windows, toolchain, windows_path, wine

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def win64(tmp_path_factory):
    toolchain()  # a clear error naming the packages to install when they are missing
    return build_windows(tmp_path_factory.mktemp("windows"))


def test_the_windows_core_replays_every_golden_vector(win64, tmp_path):
    run = wine(
        [str(win64 / "vectors.exe"), windows_path(ROOT / "spec" / "vectors"), windows_path(tmp_path)], win64
    )
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    last = run.stdout.splitlines()[-1]
    linux = build(tmp_path / "linux", sanitize=True).with_name("vectors_asan")
    here = subprocess.run(
        [str(linux), str(ROOT / "spec" / "vectors"), str(tmp_path)], capture_output=True, text=True
    )
    assert last.endswith(" passed, 0 failed") and last == here.stdout.splitlines()[-1], (
        last,
        here.stdout[-300:],
    )


def test_the_windows_controller_steps_the_script_as_linux_and_python_do(win64, tmp_path, conformance_script):
    contract, script, expected = conformance_script
    run = wine([str(win64 / "conformance.exe"), windows_path(contract), windows_path(script)], win64)
    assert run.returncode == 0, run.stderr[-2000:]
    out = [line.rstrip("\r") for line in run.stdout.splitlines()]
    linux = build(tmp_path / "linux", sanitize=True)
    here = subprocess.run(
        [str(linux), str(contract), str(script)], capture_output=True, text=True, check=True
    )
    assert out == here.stdout.splitlines()  # the same %.17g text: the same doubles
    assert out.pop(152) == "unchanged" and len(out) == 301
    for o, line in zip(expected, out[1:], strict=True):
        got = [float(x) for x in line.split()[:9]]
        assert got == pytest.approx([o.time, o.x, o.y, o.z, o.yaw, o.vx, o.vy, o.vz, o.yaw_rate], abs=1e-9)
