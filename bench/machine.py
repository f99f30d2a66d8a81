"""The machine behind a benchmark figure, recorded in every bench/results/*.json."""

from __future__ import annotations

import os
import platform
import sys
from importlib import metadata


def machine(cores_used: int) -> dict[str, object]:
    """CPU model, cores, Python and the versions of the packages the figures depend on."""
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
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "cores_used": cores_used,
        "python": sys.version.split()[0],
        "packages": versions,
    }
