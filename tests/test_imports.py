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


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_runtime_imports_without_training_stack():
    code = BLOCKER + (
        "import npc_sdk.runtime, npc_sdk.runtime.controller, npc_sdk.runtime.contract, "
        "npc_sdk.runtime.reward, npc_sdk.runtime.timeline, npc_sdk.runtime.observation, "
        "npc_sdk.runtime.policy, npc_sdk.runtime.group, npc_sdk.runtime.route, npc_sdk.policies, "
        "npc_sdk.anim_graph\n"
        "c = npc_sdk.runtime.CharacterController(); c.step(4, 0.0, 0.5)\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_runtime_loads_none_of_them_even_when_installed():
    code = (
        "import sys, npc_sdk.runtime, npc_sdk.anim_graph, npc_sdk.cli\n"
        f"print(sorted(m for m in sys.modules if m.split('.')[0] in {HEAVY!r}))\n"
    )
    out = _run(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
