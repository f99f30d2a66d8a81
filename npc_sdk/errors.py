"""Typed errors shared by every npc-sdk package.

Every error about a document (scene, animation graph, config, model) names the file, the JSON path of
the bad field and what was expected, so a user can fix it without reading a traceback.
"""

from __future__ import annotations

from pathlib import Path

__all__ = [
    "AnimGraphError",
    "ConfigError",
    "ContractError",
    "DocumentError",
    "InputError",
    "NpcSdkError",
    "SceneError",
]


class NpcSdkError(Exception):
    """Base class of every error npc-sdk raises on purpose."""


class DocumentError(NpcSdkError):
    """A document (JSON, YAML, TOML, model metadata) has a bad field.

    Args:
        message: what is wrong.
        file: the file the document came from, or None for an in-memory document.
        path: the JSON path of the bad field, e.g. ``$.states[2].duration``.
        expected: what would have been accepted.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | Path | None = None,
        path: str = "$",
        expected: str | None = None,
    ) -> None:
        self.file = None if file is None else str(file)
        self.path = path
        self.expected = expected
        self.reason = message
        where = f"{self.file or '<document>'}: {path}"
        text = f"{where}: {message}"
        if expected:
            text += f" (expected {expected})"
        super().__init__(text)


class AnimGraphError(DocumentError):
    """An animation graph document is invalid."""


class SceneError(DocumentError):
    """A scene document is invalid."""


class ConfigError(DocumentError):
    """A configuration (training config, controller parameters) is invalid."""


class ContractError(NpcSdkError):
    """A model or host does not honour the npc-sdk contract (version, tensor names, shapes)."""


class InputError(NpcSdkError, ValueError):
    """A value passed at run time is out of range: a command, a NaN sensor, a bad time step."""
