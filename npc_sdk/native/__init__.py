"""libnpc_runtime, the native runtime core in C99 (libc and libm only): its sources ship here.

:func:`build` compiles them with the Makefile beside this file; :func:`cdef` gives the public
header's declarations in the form ``cffi`` reads, for Python hosts and the conformance tests that
load the library in ABI mode. ``include/npc_runtime.h`` documents the API.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from importlib import resources
from pathlib import Path

from npc_sdk.errors import NpcSdkError

__all__ = ["HEADER", "LIBRARY", "build", "build_capi", "cdef", "onnxruntime_library", "source_dir"]

LIBRARY = "libnpc_runtime.so"
HEADER = "npc_runtime.h"


def source_dir() -> Path:
    """The folder with the Makefile, ``src/``, ``include/`` and ``tests/``."""
    return Path(str(resources.files("npc_sdk.native")))


def build(out_dir: str | Path, *, sanitize: bool = False, cc: str | None = None) -> Path:
    """Compile the library into ``out_dir`` and return its path.

    With ``sanitize``, also build ``libnpc_runtime_asan.so`` and the ``conformance`` driver under
    AddressSanitizer and UndefinedBehaviorSanitizer (returned: the driver's path).

    Raises:
        NpcSdkError: no ``make`` or C compiler, or the build failed (its output in the message).
    """
    out = Path(out_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    make = shutil.which("make")
    if make is None:
        raise NpcSdkError(
            "building libnpc_runtime needs make and a C99 compiler (apt install build-essential)"
        )
    env = dict(os.environ)
    if cc is not None:
        env["CC"] = cc
    target = str(out / ("conformance" if sanitize else LIBRARY))
    args = [make, "-s", "-C", str(source_dir()), f"O={out}"]
    args += ["sanitize"] if sanitize else [target]
    result = subprocess.run(args, capture_output=True, text=True, env=env, check=False)
    if result.returncode != 0:
        raise NpcSdkError(f"building libnpc_runtime failed:\n{result.stdout}{result.stderr}")
    return Path(target)


def onnxruntime_library() -> Path | None:
    """onnxruntime's C library inside its Python wheel (the backend ``npc_group_create`` loads), or
    None when the onnxruntime package is not installed."""
    try:
        import onnxruntime
    except ImportError:
        return None
    found = sorted(Path(onnxruntime.__file__).parent.joinpath("capi").glob("libonnxruntime.so*"))
    return found[0] if found else None


def build_capi(out_dir: str | Path) -> Path:
    """``npc-sdk build-capi``: the C ABI on the native core. Writes ``libnpc_sdk.so`` (this library under
    the C ABI's name, a drop-in for hosts linked with it), ``npc_sdk.h``, ``npc_runtime.h`` and
    ``npc_sdk_env.sh`` (it points ``NPC_ONNXRUNTIME`` at onnxruntime's C library) into ``out_dir``."""
    import shlex
    import tempfile

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        lib = build(tmp)
        dest = out / "libnpc_sdk.so"
        tmp_dest = out / ".libnpc_sdk.so.tmp"
        shutil.copy2(lib, tmp_dest)
        tmp_dest.replace(dest)
    for name in ("npc_sdk.h", HEADER, "npc_contract.h"):
        shutil.copy2(source_dir() / "include" / name, out / name)
    ort = onnxruntime_library()
    lines = [
        "# Source this before running a host linked with libnpc_sdk.so (the native core: no Python).",
        "# npc_group_create runs the model in onnxruntime's C library, found through NPC_ONNXRUNTIME.",
    ]
    if ort is not None:
        lines.append(f"export NPC_ONNXRUNTIME={shlex.quote(str(ort))}")
    else:
        lines.append("# onnxruntime is not installed here: set NPC_ONNXRUNTIME to its libonnxruntime.so")
    lines.append(f'export LD_LIBRARY_PATH={shlex.quote(str(out.resolve()))}:"${{LD_LIBRARY_PATH:-}}"')
    (out / "npc_sdk_env.sh").write_text("\n".join(lines) + "\n")
    return dest


def cdef() -> str:
    """The declarations of ``include/npc_sdk.h`` and ``include/npc_runtime.h`` for ``cffi.FFI.cdef``:
    their integer ``#define`` constants and prototypes, without include guards, includes and the
    C++ wrapper."""
    out: list[str] = []
    known: dict[str, str] = {}
    for name in ("npc_contract.h", "npc_sdk.h", HEADER):
        text = (source_dir() / "include" / name).read_text(encoding="utf-8")
        text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
        for line in text.splitlines():
            s = line.strip()
            number = re.fullmatch(r"#define\s+(\w+)\s+\(?(-?\d+)\)?", s)
            alias = re.fullmatch(r"#define\s+(\w+)\s+(\w+)", s)
            define = (number[1], number[2]) if number else None
            if alias and alias[2] in known:  # another name of an integer constant
                define = (alias[1], known[alias[2]])
            if define:
                known[define[0]] = define[1]
                out.append(f"#define {define[0]} {define[1]}")  # cffi reads plain integers
            elif s.startswith("#") or s in ('extern "C" {', "}") or not s:
                continue
            else:
                # the export and deprecation attributes are the compiler's
                out.append(line.replace("NPC_API ", "").replace("NPC_DEPRECATED ", ""))
    return "\n".join(out) + "\n"
