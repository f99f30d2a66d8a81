"""Strict field checks for JSON-like documents, shared by every loader (anim graphs, scenes, configs).

Each check returns the value or raises the loader's :class:`~npc_sdk.errors.DocumentError` subclass
with the file, the JSON path of the field and what was expected.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from npc_sdk.errors import DocumentError

__all__ = ["MAX_JSON_DEPTH", "FieldChecker", "describe", "parse_json_text", "read_json_document"]


def describe(value: Any) -> str:
    """How a value reads in an error message: ``the number -0.5``, ``the string 'up'``, ``an array``."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, (int, float)):
        return f"the number {value}"
    if isinstance(value, str):
        return "an empty string" if not value else f"the string {value!r}"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, Mapping):
        return "an object"
    return type(value).__name__


class FieldChecker:
    """Field checks that raise ``error`` (a DocumentError subclass) naming ``file``."""

    def __init__(self, error: type[DocumentError], file: str | None) -> None:
        self.error = error
        self.file = file

    def fail(self, path: str, message: str, expected: str | None = None) -> DocumentError:
        return self.error(message, file=self.file, path=path, expected=expected)

    def obj(
        self, value: Any, path: str, required: Sequence[str], optional: Sequence[str] = ()
    ) -> Mapping[str, Any]:
        """An object with exactly the allowed keys: every unknown key and missing required key is an error."""
        if not isinstance(value, Mapping):
            raise self.fail(path, f"is {describe(value)}", "an object")
        allowed = set(required) | set(optional)
        for key in value:
            if key not in allowed:
                raise self.fail(f"{path}.{key}", "unknown key", "one of " + ", ".join(sorted(allowed)))
        for key in required:
            if key not in value:
                raise self.fail(f"{path}.{key}", "is missing", "a value")
        return value

    def string(self, value: Any, path: str) -> str:
        if not isinstance(value, str) or not value:
            raise self.fail(path, f"is {describe(value)}", "a non-empty string")
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            raise self.fail(path, "holds a lone surrogate (\\ud800-\\udfff)", "UTF-8 text") from None
        return value

    def boolean(self, value: Any, path: str) -> bool:
        if not isinstance(value, bool):
            raise self.fail(path, f"is {describe(value)}", "true or false")
        return value

    def number(
        self, value: Any, path: str, lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False
    ) -> float:
        """A finite number in [lo, hi] (or (lo, hi] with ``lo_open``); booleans are not numbers."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(path, f"is {describe(value)}", "a number")
        x = float(value)
        if not math.isfinite(x):
            raise self.fail(path, f"is {value}", "a finite number")
        if x < lo or (lo_open and x == lo) or x > hi:
            lo_text = f"> {lo:g}" if lo_open else f">= {lo:g}"
            if hi == math.inf:
                rng = f"a number {lo_text}"
            elif lo == -math.inf:
                rng = f"a number <= {hi:g}"
            elif lo_open:
                rng = f"a number {lo_text} and <= {hi:g}"
            else:
                rng = f"a number in [{lo:g}, {hi:g}]"
            raise self.fail(path, f"is {x:g}", rng)
        return x

    def integer(self, value: Any, path: str, lo: int, hi: int) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise self.fail(path, f"is {describe(value)}", f"an integer in [{lo}, {hi}]")
        return value

    def array(self, value: Any, path: str, *, non_empty: bool = False) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(path, f"is {describe(value)}", "an array")
        if non_empty and not value:
            raise self.fail(path, "is empty", "at least one entry")
        return value


MAX_JSON_DEPTH = 64
"""Documents nest at most this deep (the scene, graph and config formats need 6)."""


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"duplicate key {key!r} in one object")
        out[key] = value
    return out


def _finite_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"{text} is beyond the range of a double")
    return value


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number (use a finite number)")


def _outside_strings(text: str):
    """The (index, character) pairs of ``text`` that lie outside JSON string literals."""
    in_string = escaped = False
    for i, ch in enumerate(text):
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        else:
            yield i, ch


def _depth(text: str) -> int:
    """How deep the brackets of ``text`` nest, outside strings (before parsing: deep nesting would
    exhaust the parser's recursion)."""
    depth = deepest = 0
    for _, ch in _outside_strings(text):
        if ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _constant_at(text: str) -> str:
    """Where the first NaN or Infinity outside strings is: " at line L, column C" ("" if none)."""
    for i, _ in _outside_strings(text):
        if text.startswith(("NaN", "Infinity"), i):
            line = text.count("\n", 0, i) + 1
            return f" at line {line}, column {i - (text.rfind(chr(10), 0, i) + 1) + 1}"
    return ""


def parse_json_text(text: str) -> Any:
    """Strict JSON: NaN and Infinity literals, duplicate keys, nesting deeper than MAX_JSON_DEPTH and
    numbers too long to read are ``ValueError`` (json.JSONDecodeError for the grammar)."""
    if _depth(text) > MAX_JSON_DEPTH:
        raise ValueError(f"nests deeper than {MAX_JSON_DEPTH} levels")
    return json.loads(
        text, object_pairs_hook=_no_duplicates, parse_constant=_no_constant, parse_float=_finite_float
    )


def read_json_document(path: str | Path, error: type[DocumentError]) -> Any:
    """The parsed JSON at ``path``; an unreadable, undecodable or bad file is ``error`` naming the file
    and, for the grammar, the line (strict JSON: :func:`parse_json_text`)."""
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise error(f"cannot be read: {e.strerror or e}", file=p) from e
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as e:
        raise error(f"is not UTF-8 text (byte {e.start}): a JSON document was expected", file=p) from None
    try:
        return parse_json_text(text)
    except json.JSONDecodeError as e:
        raise error(f"is not valid JSON: {e.msg} at line {e.lineno}, column {e.colno}", file=p) from None
    except ValueError as e:  # duplicate keys, NaN/Infinity, nesting, numbers too long to read
        where = _constant_at(text) if "is not a JSON number" in str(e) else ""
        raise error(f"is not valid JSON: {e}{where}", file=p) from None
