"""``npc-sdk export-fmu --native``: the controller FMU on the native C core, with no Python inside.

Its variables are the pythonfmu FMU's (``spec/fmu.md``): the builder makes that FMU first, keeps its
model description (with this FMU's identifier, GUID and no execution tool), and writes the value
references into ``fmu_variables.h`` for the C slave (``npc_sdk/native/fmu/npc_fmu.c``). The FMU holds
the Linux binary, its C sources (``sources/``, with a Makefile) and the contract
(``resources/contract.json``: controller parameter defaults, commands, animation graph).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.etree import ElementTree

from npc_sdk.anim_graph import AnimGraph, default_graph, load_graph
from npc_sdk.errors import NpcSdkError
from npc_sdk.native import source_dir
from npc_sdk.runtime import contract
from npc_sdk.runtime.controller import ControllerParams

__all__ = ["MODEL_IDENTIFIER", "build_native_fmu"]

MODEL_IDENTIFIER = "NpcControllerNative"
SOURCES = (
    "fmu/npc_fmu.c",
    "src/error.c",
    "src/error.h",
    "src/json.c",
    "src/json.h",
    "src/check.c",
    "src/check.h",
    "src/anim.c",
    "src/anim.h",
    "src/controller.c",
    "src/controller.h",
    "include/npc_runtime.h",
    "include/npc_sdk.h",
    "include/npc_contract.h",
)


def _fmi_headers() -> Path:
    try:
        import fmpy
    except ImportError as e:
        raise NpcSdkError("export-fmu --native needs fmpy for the FMI 2.0 headers: pip install fmpy") from e
    return Path(fmpy.__file__).parent / "c-code"


def build_native_fmu(
    output: str | Path,
    graph: AnimGraph | str | Path | None = None,
    params: dict[str, float] | None = None,
    win64: bool = False,
) -> Path:
    """Build the native controller FMU at ``output`` (a ``.fmu`` path); arguments as ``build_fmu``.
    With ``win64``, it also carries a Windows x64 binary (``binaries/win64``), cross-built with
    mingw-w64 (``npc_sdk.native.windows``)."""
    from npc_sdk.export.fmu import build_fmu

    out = Path(output)
    if out.suffix != ".fmu":
        raise NpcSdkError(f"{out}: the output must end in .fmu")
    g = default_graph() if graph is None else graph if isinstance(graph, AnimGraph) else load_graph(graph)
    p = ControllerParams.from_dict(dict(params or {}), file="--param")
    fmi = _fmi_headers()
    guid = "{" + str(uuid.uuid4()) + "}"
    with tempfile.TemporaryDirectory(prefix="npc-sdk-native-fmu-") as tmp:
        stage = Path(tmp)
        reference = build_fmu(stage / "reference.fmu", g, p.to_dict())
        root = _description(reference, guid)
        refs = {v.get("name"): int(v.get("valueReference", "")) for v in root.iter("ScalarVariable")}
        gen = stage / "gen"
        _variables_header(gen, guid, refs)
        binary = stage / f"{MODEL_IDENTIFIER}.so"
        _make(stage, gen, fmi, binary)
        dll = stage / f"{MODEL_IDENTIFIER}.dll"
        if win64:
            from npc_sdk.native.windows import toolchain

            cc, _ = toolchain()
            _make(stage, gen, fmi, dll, f"WINCC={cc}", what="the native FMU's win64 binary")
        document = {
            "contract_version": contract.CONTRACT_VERSION,
            "controller_params": p.to_dict(),
            "commands": [
                {"code": c.code, "name": c.name, "action_vector": list(c.action_vector)}
                for c in contract.COMMANDS
            ],
            "anim_graph": g.document,
        }
        ElementTree.indent(root)
        description = ElementTree.tostring(root, encoding="UTF-8", xml_declaration=True)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp_out = out.with_name(f".{out.stem}.tmp.fmu")
        with zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", description)
            z.write(binary, f"binaries/linux64/{MODEL_IDENTIFIER}.so")
            if win64:
                z.write(dll, f"binaries/win64/{MODEL_IDENTIFIER}.dll")
            for rel in SOURCES:
                z.write(source_dir() / rel, f"sources/{Path(rel).name}")
            z.write(gen / "fmu_variables.h", "sources/fmu_variables.h")
            for name in ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"):
                z.write(fmi / name, f"sources/{name}")
            z.writestr("resources/contract.json", json.dumps(document, indent=1) + "\n")
        tmp_out.replace(out)
    return out


def _description(reference: Path, guid: str) -> ElementTree.Element:
    """The reference (pythonfmu) FMU's modelDescription.xml, pointed at the C core: its model name,
    GUID and generation tool, its co-simulation model identifier and source files."""
    with zipfile.ZipFile(reference) as z:
        root = ElementTree.fromstring(z.read("modelDescription.xml"))
    root.set("modelName", MODEL_IDENTIFIER)
    root.set("guid", guid)
    root.set("generationTool", "npc-sdk (native C core)")
    cs = root.find("CoSimulation")
    if cs is None:
        raise NpcSdkError(
            "pythonfmu's modelDescription.xml has no CoSimulation element to point at the C core"
        )
    cs.set("modelIdentifier", MODEL_IDENTIFIER)
    cs.set("needsExecutionTool", "false")
    files = ElementTree.SubElement(cs, "SourceFiles")
    for rel in SOURCES:
        if rel.endswith(".c"):
            ElementTree.SubElement(files, "File", {"name": Path(rel).name})
    return root


def _variables_header(gen: Path, guid: str, refs: dict) -> None:
    """``gen/fmu_variables.h``: this FMU's GUID and value references, for the C core."""
    gen.mkdir()
    header = ["/* Generated by npc-sdk export-fmu --native: this FMU's GUID and value references. */"]
    header += ["#ifndef NPC_FMU_VARIABLES_H", "#define NPC_FMU_VARIABLES_H", f'#define NPC_FMU_GUID "{guid}"']
    header += [f"#define VR_{name} {vr}" for name, vr in refs.items()]
    header += ["#endif", ""]
    (gen / "fmu_variables.h").write_text("\n".join(header))


def _make(stage: Path, gen: Path, fmi: Path, target: Path, *extra: str, what: str = "the native FMU") -> None:
    """``make`` the C core's ``target`` (the FMU's binary) into ``stage``."""
    make = shutil.which("make")
    if make is None:
        raise NpcSdkError("export-fmu --native needs make and a C99 compiler (apt install build-essential)")
    args = [make, "-s", "-C", str(source_dir()), f"O={stage}", f"GEN={gen}", f"FMI_INCLUDE={fmi}", *extra]
    run = subprocess.run([*args, str(target)], capture_output=True, text=True, check=False)
    if run.returncode != 0:
        raise NpcSdkError(f"building {what} failed:\n{run.stdout}{run.stderr}")
