"""The machine behind a benchmark figure, recorded in every bench/results/*.json."""

from __future__ import annotations

import os
import platform
import sys
from datetime import UTC, datetime
from importlib import metadata
from pathlib import Path


def machine(cores_used: int) -> dict[str, object]:
    """CPU model, cores, Python and the versions of the packages the figures depend on; when, by which
    command, and the 1-minute load average as the figures are written (the benchmark's own core
    included: about 1 on an otherwise quiet machine)."""
    cpu = platform.processor() or platform.machine()
    if os.path.exists("/proc/cpuinfo"):  # Linux names the model there; elsewhere platform's answer stays
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    versions = {}
    for pkg in ("numpy", "onnxruntime", "torch", "pymunk", "numba"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    script = Path(sys.argv[0])
    command = " ".join([".venv/bin/python", f"bench/{script.name}", *sys.argv[1:]])
    return {
        "date": datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "command": command,
        "load_average": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
        "cpu": cpu,
        "cores": os.cpu_count(),
        "cores_used": cores_used,
        "python": sys.version.split()[0],
        "packages": versions,
    }


def write_result(path, result: dict) -> int:
    """Write a benchmark's ``result`` to ``path`` (a temporary name, then renamed), print it, return 0."""
    import json

    from npc_sdk.io import atomic_write_text

    atomic_write_text(path, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0
