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
