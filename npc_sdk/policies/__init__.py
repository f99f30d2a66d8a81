"""Trained policies that ship inside the package, so NPCs navigate right after ``pip install``.

``guided.onnx`` is the route-guided policy (the ``guided`` preset; ``README.md`` beside it has its
test figures and the command and config that trained it), ``guided.int8.onnx`` its int8 variant, and
``guided-small.onnx`` the compact policy distilled from it (a twelfth of the operations, the same
contract; ``policy_path("guided-small")``).
Both load with :class:`npc_sdk.runtime.OnnxPolicy`; :meth:`npc_sdk.runtime.NpcGroup.from_default_policy`
uses the float one.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from npc_sdk.errors import ContractError

__all__ = ["DEFAULT_POLICY", "policy_path", "resolve_policy"]

DEFAULT_POLICY = "guided"
"""The shipped policy :meth:`NpcGroup.from_default_policy` and ``npc-sdk play`` use."""


def policy_path(name: str = DEFAULT_POLICY, int8: bool = False) -> Path:
    """The file of the shipped policy ``name`` (``int8``: its int8 variant)."""
    file = f"{name}.int8.onnx" if int8 else f"{name}.onnx"
    path = Path(str(resources.files(__package__).joinpath(file)))
    if not path.is_file():
        shipped = sorted(p.name for p in Path(str(resources.files(__package__))).glob("*.onnx"))
        raise ContractError(
            f"{path}: no shipped policy {file!r} (this package holds: {', '.join(shipped) or 'none'})"
        )
    return path


def resolve_policy(arg: str | Path) -> Path:
    """A policy named on a command line: a file that exists, or the name of a shipped one
    (``guided-small.onnx``, ``guided-small``)."""
    path = Path(arg)
    if path.exists() or path.parent != Path("."):
        return path
    name = path.name.removesuffix(".onnx")
    int8 = name.endswith(".int8")
    try:
        return policy_path(name.removesuffix(".int8"), int8=int8)
    except ContractError as e:
        raise ContractError(f"{arg}: no such file, and {e}") from None
