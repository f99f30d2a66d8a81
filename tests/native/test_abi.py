"""The C ABI's one face: every function the headers declare is what the native library exports (and
nothing else: its internals are hidden), what the Python build of the ABI defines, and the
constants of the header are the Python contract's."""

from __future__ import annotations

import inspect
import re
import shutil
import subprocess

from npc_sdk.native import build, source_dir
from npc_sdk.runtime import capi, contract

HEADERS = ("npc_sdk.h", "npc_runtime.h")


def _functions(name: str) -> set[str]:
    text = (source_dir() / "include" / name).read_text(encoding="utf-8")
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return set(re.findall(r"^NPC_API [^;(]*?\b(npc_\w+)\(", text, flags=re.M))


def test_the_library_exports_the_headers_functions_and_hides_the_rest(tmp_path):
    nm = shutil.which("nm")
    assert nm, "nm (binutils) is needed"
    lib = build(tmp_path)
    out = subprocess.run([nm, "-D", "--defined-only", str(lib)], capture_output=True, text=True, check=True)
    exported = {line.split()[-1] for line in out.stdout.splitlines() if line.split()[-2] in "TtWw"}
    declared = set().union(*(_functions(h) for h in HEADERS))
    assert len(declared) >= 45
    assert exported == declared, (sorted(exported - declared)[:10], sorted(declared - exported)[:10])


def test_the_python_build_defines_every_function_of_npc_sdk_h():
    """bind() calls one _bind_* helper per group of calls; together they define the header's functions."""
    helpers = re.findall(r"^    (_bind_\w+)\(ffi\)", inspect.getsource(capi.bind), flags=re.M)
    assert len(helpers) >= 2
    sources = "".join(inspect.getsource(getattr(capi, name)) for name in helpers)
    defined = re.findall(r"^    def (npc_\w+)\(", sources, flags=re.M)
    assert len(defined) == len(set(defined)), "a function is defined twice"
    assert set(defined) == _functions("npc_sdk.h")


def test_the_headers_constants_are_the_contracts():
    header = "".join(
        (source_dir() / "include" / h).read_text(encoding="utf-8") for h in ("npc_sdk.h", "npc_contract.h")
    )
    consts = dict(re.findall(r"#define (NPC_\w+) (\S+)", header))
    assert float(consts["NPC_PHASE_STEP"]) == contract.PHASE_STEP
    assert int(consts["NPC_MAX_EVENTS"]) == capi.NPC_MAX_EVENTS
    assert int(consts["NPC_IMAGE_SIZE"]) == contract.IMAGE_SIZE
    for code, kind in enumerate(contract.LINK_KINDS):
        assert int(consts[f"NPC_LINK_{kind.upper()}"]) == code
    assert consts["NPC_CONTRACT_VERSION"] == f'"{contract.CONTRACT_VERSION}"'


def test_the_generated_contract_header_is_current():
    """npc_contract.h is what `python -m npc_sdk.native.constants` writes from the Python contract."""
    from npc_sdk.native.constants import HEADER_PATH, render

    assert HEADER_PATH.read_text(encoding="utf-8") == render(), "run python -m npc_sdk.native.constants"
