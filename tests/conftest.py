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


_NO_PRETRAINING = {"hard_episodes": 0, "easy_episodes": 0, "dagger_rounds": 0, "replay_coef": 0.0}


def _tiny_config(preset: str = "base", **overrides):
    """The tests' tiny training config: ``preset`` on the playground, 4 episodes of at most 30
    decisions, one worker, no pretraining. Each keyword overrides a section's fields (a dict, merged)
    or a top-level field (``checkpoint_every=8``)."""
    from npc_sdk.train.config import load_config

    values: dict = {
        "env": {"scene": "playground", "max_decisions": 30},
        "curriculum": {"max_episodes": 4, "window": 4},
        "a3c": {"workers": 1, "n_steps": 10},
        "pretrain": dict(_NO_PRETRAINING),
    }
    for key, value in overrides.items():
        values[key] = {**values.get(key, {}), **value} if isinstance(value, dict) else value
    return load_config(None, preset, values)


@pytest.fixture(scope="session")
def tiny_config():
    """``tiny_config(preset="base", **overrides)``: the tests' tiny training config (see _tiny_config)."""
    return _tiny_config


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """``tiny_run(preset="base")``: the run directory of the tiny config of ``preset``, trained once
    per test session and shared. Tests read it and write elsewhere."""
    from npc_sdk.train.trainer import train

    runs: dict[str, Path] = {}

    def get(preset: str = "base") -> Path:
        if preset not in runs:
            run = tmp_path_factory.mktemp(f"tiny-{preset}") / "run"
            train(_tiny_config(preset), run, progress=False)
            runs[preset] = run
        return runs[preset]

    return get


@pytest.fixture(scope="session")
def tiny_exports(tiny_run, tmp_path_factory):
    """``{preset: (run, model.onnx, ExportReport)}`` for base, var2 and guided: each tiny run exported
    once per session (base also as int8, at its own name, its paths in base's report)."""
    from npc_sdk.export.onnx import export_policy

    root = tmp_path_factory.mktemp("tiny-onnx")
    out = {}
    for preset in ("base", "var2", "guided"):
        run = tiny_run(preset)
        report = export_policy(run, root / f"{preset}.onnx")
        if preset == "base":  # the int8 model at its own name: --int8 writes it to OUTPUT
            int8 = export_policy(run, root / f"{preset}.int8.onnx", int8=True)
            report.int8_path, report.int8_bytes, report.int8_agreement = (
                int8.int8_path,
                int8.int8_bytes,
                int8.int8_agreement,
            )
        out[preset] = (run, root / f"{preset}.onnx", report)
    return out
