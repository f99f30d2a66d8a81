"""``npc-sdk export-fmu``: the character controller as an FMI 2.0 co-simulation FMU (pythonfmu).

The FMU carries the model script (``fmu_slave.py``), a copy of the standard-library-only modules of
npc_sdk the controller runs on, the animation graph document (``resources/anim_graph.json``) and the
parameter defaults (``resources/params.json``). See ``spec/fmu.md`` for its variables.

The copy is the package ``_npc_sdk_fmu`` (every ``npc_sdk`` name in the copied modules and the script
renamed), so a Python master that loads the FMU keeps its own installed ``npc_sdk`` in ``sys.modules``.
"""

from __future__ import annotations

import json
import re
import shutil
import sys
import tempfile
from pathlib import Path

from npc_sdk.anim_graph import AnimGraph, default_graph, load_graph
from npc_sdk.errors import NpcSdkError
from npc_sdk.runtime.controller import ControllerParams

__all__ = ["EMBEDDED_MODULES", "build_fmu"]

PACKAGE = Path(__file__).resolve().parents[1]
EMBEDDED_MODULES = (
    "__init__.py",
    "errors.py",
    "validation.py",
    "anim_graph/__init__.py",
    "anim_graph/document.py",
    "anim_graph/player.py",
    "anim_graph/default_humanoid.json",
    "runtime/__init__.py",
    "runtime/contract.py",
    "runtime/controller.py",
)
"""The npc_sdk files inside the FMU: the controller and what it imports, nothing that needs numpy."""


EMBEDDED_PACKAGE = "_npc_sdk_fmu"
"""The name of the npc_sdk copy inside the FMU: not ``npc_sdk``, which the master may have installed."""


def _renamed(source: str) -> str:
    return re.sub(r"\bnpc_sdk\b", EMBEDDED_PACKAGE, source)


def build_fmu(
    output: str | Path,
    graph: AnimGraph | str | Path | None = None,
    params: dict[str, float] | None = None,
) -> Path:
    """Build the controller FMU at ``output`` (a ``.fmu`` path).

    Args:
        graph: the animation graph (a document path or an AnimGraph); the default humanoid graph if None.
        params: controller parameter defaults to bake in (``ControllerParams`` fields); hosts can still
            set every parameter before initialisation.
    """
    try:
        from pythonfmu.builder import FmuBuilder
    except ImportError as e:
        raise NpcSdkError("export-fmu needs pythonfmu: pip install 'npc-sdk[fmu]'") from e
    out = Path(output)
    if out.suffix != ".fmu":
        raise NpcSdkError(f"{out}: the output must end in .fmu")
    g = default_graph() if graph is None else graph if isinstance(graph, AnimGraph) else load_graph(graph)
    p = ControllerParams.from_dict(dict(params or {}), file="--param")
    with tempfile.TemporaryDirectory(prefix="npc-sdk-fmu-") as tmp:
        stage = Path(tmp)
        pkg = stage / EMBEDDED_PACKAGE
        for rel in EMBEDDED_MODULES:
            dst = pkg / rel
            dst.parent.mkdir(parents=True, exist_ok=True)
            if rel.endswith(".py"):
                dst.write_text(_renamed((PACKAGE / rel).read_text(encoding="utf-8")), encoding="utf-8")
            else:
                shutil.copy2(PACKAGE / rel, dst)
        (stage / "anim_graph.json").write_text(json.dumps(g.document, indent=1) + "\n")
        (stage / "params.json").write_text(json.dumps(p.to_dict(), indent=1) + "\n")
        script = stage / "script" / "npc_controller.py"
        script.parent.mkdir()
        script.write_text(_renamed(Path(__file__).with_name("fmu_slave.py").read_text(encoding="utf-8")))
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp_out = out.with_name(f".{out.stem}.tmp.fmu")
        # The builder imports the script to describe the model: let it find the staged copy, then forget it.
        sys.path.insert(0, str(stage))
        try:
            built = FmuBuilder.build_FMU(
                script,
                dest=tmp_out,
                project_files=[pkg, stage / "anim_graph.json", stage / "params.json"],
                needsExecutionTool="true",
                canHandleVariableCommunicationStepSize="true",
            )
        finally:
            sys.path.remove(str(stage))
            for name in [m for m in sys.modules if m.split(".")[0] == EMBEDDED_PACKAGE]:
                del sys.modules[name]
        Path(built).replace(out)
    return out
