"""Shared test fixtures and the hypothesis profile (no deadlines: CI machines have 2 busy cores)."""

from __future__ import annotations

import copy
import json
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile(
    "npc", deadline=None, max_examples=150, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile("npc")

# Built heightfields go to a throw-away cache, never the user's ~/.cache/npc-sdk.
os.environ.setdefault("NPC_SDK_CACHE", tempfile.mkdtemp(prefix="npc-sdk-test-cache-"))

ROOT = Path(__file__).resolve().parents[1]
SPEC = ROOT / "spec"


@pytest.fixture
def default_document() -> dict:
    """A fresh, mutable copy of the default humanoid graph document."""
    from npc_sdk.anim_graph import default_graph

    return copy.deepcopy(json.loads(json.dumps(default_graph().document)))


@pytest.fixture
def document_error(tmp_path):
    """``document_error(doc, load, parse, error)``: the ``error`` that ``doc`` raises when read from a
    file with ``load``; a document holding NaN or infinity, which a JSON file cannot (its reader refuses
    the literals), goes to ``parse`` as a parsed document instead. The error names the file."""

    def check(doc: dict, load, parse, error: type[Exception]):
        f = tmp_path / "document.json"
        try:
            f.write_text(json.dumps(doc, allow_nan=False))
        except ValueError:
            with pytest.raises(error) as info:
                parse(doc, file=f)
        else:
            with pytest.raises(error) as info:
                load(f)
        assert info.value.file == str(f)
        return info.value

    return check
