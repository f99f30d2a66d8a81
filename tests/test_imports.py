"""The runtime is what hosts ship: it must import without the training stack."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("torch", "pymunk", "gymnasium", "numba", "matplotlib", "onnx")

BLOCKER = f"""
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {HEAVY!r}:
            raise ImportError("blocked for the test: " + name)
        return None
sys.meta_path.insert(0, Block())
"""


def _printed(code: str) -> str:
    """What ``code`` prints, run in a fresh interpreter (which must succeed)."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip()


def test_runtime_imports_without_training_stack():
    code = BLOCKER + (
        "import npc_sdk.runtime, npc_sdk.runtime.controller, npc_sdk.runtime.contract, "
        "npc_sdk.runtime.reward, npc_sdk.runtime.timeline, npc_sdk.runtime.observation, "
        "npc_sdk.runtime.policy, npc_sdk.runtime.group, npc_sdk.runtime.route, npc_sdk.policies, "
        "npc_sdk.anim_graph\n"
        "c = npc_sdk.runtime.CharacterController(); c.step(4, 0.0, 0.5)\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))\n"
    )
    assert _printed(code) == "[]"


def test_runtime_loads_none_of_them_even_when_installed():
    code = (
        "import sys, npc_sdk.runtime, npc_sdk.anim_graph, npc_sdk.cli\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))\n"
    )
    assert _printed(code) == "[]"


def test_checkpoints_and_the_a3c_worker_import_without_the_trainer_or_the_teacher():
    """Export and evaluation read checkpoints without the multiprocessing trainer; the A3C worker
    (and its replay of the demonstrations) without the A* teacher."""
    code = (
        "import sys, npc_sdk.train.checkpoint, npc_sdk.train.a3c, npc_sdk.train.demos\n"
        "print(sorted(m for m in ('npc_sdk.train.trainer', 'npc_sdk.train.imitation', "
        "'npc_sdk.sim_reference.astar_agent', 'npc_sdk.sim_reference') if m in sys.modules))\n"
    )
    assert _printed(code) == "[]"


def test_the_config_and_the_task_defaults_import_without_the_simulation():
    code = BLOCKER.replace("'onnx')", "'onnx', 'numpy')") + (
        "import npc_sdk.task_params, npc_sdk.train.config\n"
        "from npc_sdk.train.config import PRESETS, TABLE_I_PRESETS\n"
        "print(TABLE_I_PRESETS, npc_sdk.task_params.TASK_DEFAULTS.easy_radius)\n"
    )
    assert _printed(code) == "('base', 'var1', 'var2', 'var3') 4.5"


def test_the_lazy_runtime_names_are_declared_for_type_checkers():
    """npc_sdk.runtime serves some names on first use; its TYPE_CHECKING block imports the same names
    from the same modules, so IDEs and type checkers see them, and each resolves to that object."""
    import ast
    import importlib
    from pathlib import Path

    import npc_sdk.runtime as runtime

    tree = ast.parse(Path(runtime.__file__).read_text(encoding="utf-8"))
    block = next(
        n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING"
    )
    declared = {a.name: imp.module for imp in block.body for a in imp.names}
    assert declared == runtime._LAZY
    for name, module in declared.items():
        assert getattr(runtime, name) is getattr(importlib.import_module(module), name)
        assert name in runtime.__all__


def _import_graph() -> dict[str, set[str]]:
    """Each npc_sdk module's imports of other npc_sdk modules, at any depth of the module (a lazy import
    in a function counts; a TYPE_CHECKING block does not)."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    paths = {}
    for p in (root / "npc_sdk").rglob("*.py"):
        name = ".".join(p.relative_to(root).with_suffix("").parts).removesuffix(".__init__")
        paths[name] = p
    graph = {}
    for name, p in paths.items():
        tree = ast.parse(p.read_text(encoding="utf-8"))
        skipped = {
            id(n)
            for block in ast.walk(tree)
            if isinstance(block, ast.If) and getattr(block.test, "id", "") == "TYPE_CHECKING"
            for n in ast.walk(block)
        }
        out = set()
        for n in ast.walk(tree):
            if id(n) in skipped:
                continue
            if isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                out |= {
                    f"{n.module}.{a.name}" if f"{n.module}.{a.name}" in paths else n.module for a in n.names
                }
            elif isinstance(n, ast.Import):
                out |= {a.name for a in n.names}
        graph[name] = {m for m in out if m in paths and m != name}
    return graph


def test_no_module_of_the_package_imports_itself_through_others():
    """No import circle, lazy imports included: each module's imports reach back to it nowhere."""
    graph = _import_graph()
    assert "npc_sdk.sim_reference.scene_doc" in graph["npc_sdk.sim_reference.generator"]  # the graph is read
    circles = []
    for start in graph:
        seen, todo = set(), list(graph[start])
        while todo:
            m = todo.pop()
            if m == start:
                circles.append(start)
                break
            if m not in seen:
                seen.add(m)
                todo.extend(graph[m])
    assert circles == []
