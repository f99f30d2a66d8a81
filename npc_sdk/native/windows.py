"""Windows x64 builds of the native core, cross-compiled with mingw-w64 and run with wine64.

``build_windows(DIR)`` writes ``DIR/win64/``: ``npc_sdk.dll`` (the C ABI, ``npc_sdk.h``) with its
import library ``libnpc_sdk.dll.a``, and the static ``vectors.exe`` and ``conformance.exe`` drivers.
``onnxruntime_dll()`` takes onnxruntime's Windows C library (``onnxruntime.dll``) out of the
onnxruntime ``win_amd64`` wheel of the installed version, fetched once with pip into the cache.
``wine()`` runs a Windows program in a wine prefix of its own in the cache. Debian's packages:
``gcc-mingw-w64-x86-64-posix`` (the compiler, with POSIX threads) and ``wine64``.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

from npc_sdk.errors import NpcSdkError

__all__ = ["PACKAGES", "WINCC", "build_capi_windows", "build_windows", "onnxruntime_dll", "toolchain", "wine"]

WINCC = "x86_64-w64-mingw32-gcc-posix"
PACKAGES = ("gcc-mingw-w64-x86-64-posix", "wine64")
"""Debian's packages the Windows build and its tests need (``.ci/run`` installs them)."""


def _cache() -> Path:
    return Path(os.environ.get("NPC_SDK_CACHE", Path.home() / ".cache" / "npc-sdk"))


def toolchain() -> tuple[str, str]:
    """The mingw-w64 compiler and the wine64 loader; a clear error naming the packages when absent."""
    cc = shutil.which(os.environ.get("WINCC", WINCC))
    loader = shutil.which("wine64") or (
        "/usr/lib/wine/wine64" if Path("/usr/lib/wine/wine64").exists() else None
    )
    missing = [p for p, found in zip(PACKAGES, (cc, loader), strict=True) if not found]
    if missing:
        raise NpcSdkError(
            f"the Windows x64 build needs mingw-w64 and wine64: apt-get install {' '.join(missing)} "
            "(Debian's packages)"
        )
    return str(cc), str(loader)


def build_windows(out_dir: str | Path) -> Path:
    """Cross-build the Windows DLL and drivers into ``out_dir/win64``; returns that folder."""
    from npc_sdk.native import source_dir

    cc, _ = toolchain()
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    args = ["make", "-s", "-C", str(source_dir()), f"O={out}", f"WINCC={cc}", "windows"]
    run = subprocess.run(args, capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise NpcSdkError(f"the Windows build failed ({' '.join(args)}):\n{run.stdout}{run.stderr}")
    return out / "win64"


def build_capi_windows(out_dir: str | Path) -> Path:
    """``npc-sdk build-capi --windows``: a folder a Windows host ships as it is: ``npc_sdk.dll`` and
    its import library, the headers, and onnxruntime's ``onnxruntime.dll`` beside them (Windows
    finds a DLL in the program's folder; ``NPC_ONNXRUNTIME`` may name another). Returns the DLL."""
    import tempfile

    from npc_sdk.native import HEADER, source_dir

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        win = build_windows(tmp)
        for name in ("npc_sdk.dll", "libnpc_sdk.dll.a"):
            shutil.copy2(win / name, out / f".{name}.tmp")
            (out / f".{name}.tmp").replace(out / name)
    for name in ("npc_sdk.h", HEADER, "npc_contract.h"):
        shutil.copy2(source_dir() / "include" / name, out / name)
    for dll in onnxruntime_dll().parent.glob("*.dll"):
        shutil.copy2(dll, out / dll.name)
    return out / "npc_sdk.dll"


def onnxruntime_dll(version: str | None = None) -> Path:
    """``onnxruntime.dll`` of onnxruntime ``version`` (default: the installed one), from its
    ``win_amd64`` wheel, fetched with pip once into ``$NPC_SDK_CACHE/onnxruntime-win/VERSION``."""
    if version is None:
        import onnxruntime

        version = onnxruntime.__version__
    folder = _cache() / "onnxruntime-win" / version
    dll = folder / "onnxruntime.dll"
    if dll.exists():
        return dll
    folder.mkdir(parents=True, exist_ok=True)
    wheels = folder / "wheel"
    cmd = [sys.executable, "-m", "pip", "download", f"onnxruntime=={version}", "--platform", "win_amd64"]
    cmd += ["--only-binary=:all:", "--python-version", "3.11", "--no-deps", "-q", "-d", str(wheels)]
    run = subprocess.run(cmd, capture_output=True, text=True, check=False, timeout=600)
    found = sorted(wheels.glob("onnxruntime-*win_amd64.whl"))
    if run.returncode != 0 or not found:
        raise NpcSdkError(
            f"onnxruntime {version}'s Windows wheel could not be fetched ({' '.join(cmd)}):\n{run.stderr}"
        )
    with zipfile.ZipFile(found[0]) as z:
        for name in z.namelist():
            if name.startswith("onnxruntime/capi/") and name.endswith(".dll"):
                tmp = folder / f".{Path(name).name}.tmp"
                tmp.write_bytes(z.read(name))
                tmp.replace(folder / Path(name).name)
    shutil.rmtree(wheels, ignore_errors=True)
    if not dll.exists():
        raise NpcSdkError(f"{found[0]}: holds no onnxruntime/capi/onnxruntime.dll")
    return dll


def wine(args: list[str], cwd: str | Path, env: dict[str, str] | None = None, timeout: float = 600):
    """Run a Windows program under wine64 (its own prefix in the cache, wine's chatter off). The
    Linux ``NPC_ONNXRUNTIME`` is not passed on (``env`` may give a Windows one)."""
    _, loader = toolchain()
    prefix = _cache() / "wine"
    prefix.mkdir(parents=True, exist_ok=True)
    inherited = {k: v for k, v in os.environ.items() if k != "NPC_ONNXRUNTIME"}  # a Linux path there
    full = {**inherited, "WINEPREFIX": str(prefix), "WINEDEBUG": "-all", **(env or {})}
    return subprocess.run([loader, *args], cwd=cwd, env=full, capture_output=True, text=True, timeout=timeout)


def windows_path(path: str | Path) -> str:
    """A Linux path as wine's programs see it (the Z: drive)."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")
