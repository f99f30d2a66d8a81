"""The JavaScript host of examples/js_host, written from spec/ and the sidecar alone, replays the
golden vectors: its observation, frame stack, sampler and axis map equal the reference runtime's."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_javascript_host_replays_the_golden_vectors():
    node = shutil.which("node")
    assert node, "node (Debian's nodejs) is needed: .ci/run installs it"
    run = subprocess.run(
        [node, str(ROOT / "examples" / "js_host" / "host.mjs"), str(ROOT / "spec" / "vectors")],
        capture_output=True, text=True, timeout=120, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    last = run.stdout.splitlines()[-1]
    assert last.endswith(" passed, 0 failed") and int(last.split()[0]) >= 150, last
