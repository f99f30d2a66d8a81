"""House rules a reviewer would otherwise check by hand: short functions, outside the tests."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LIMIT = 100
"""Lines a function may span, its docstring and nested functions included."""
CODE = ("npc_sdk", "bench", "examples")
"""Where the functions are: the package, the benchmarks, the examples (everything but the tests)."""

STILL_LONG: dict[tuple[str, str], int] = {}
"""The functions over the limit today, each at most as long as it is: none may grow, none may join
(the last three, NpcGroup._decide, navgraph._expand and raycast._cast, were split with their
benchmarks beside them)."""


def _lengths() -> dict[tuple[str, str], int]:
    out = {}
    for path in sorted(p for folder in CODE for p in (ROOT / folder).rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                out[(path.relative_to(ROOT).as_posix(), node.name)] = node.end_lineno - node.lineno + 1
    return out


def test_no_function_outside_the_tests_is_over_a_hundred_lines():
    lengths = _lengths()
    assert len(lengths) > 500  # the walk found the package
    long = {key: n for key, n in lengths.items() if n > LIMIT}
    new = sorted(set(long) - set(STILL_LONG))
    assert not new, f"over {LIMIT} lines: {[(k, long[k]) for k in new]}"
    for key, n in long.items():
        assert n <= STILL_LONG[key], f"{key} grew to {n} lines (was {STILL_LONG[key]})"
    assert set(STILL_LONG) <= set(lengths)
