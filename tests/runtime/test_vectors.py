"""The golden vectors of spec/vectors: the Python runtime replays them, the generator writes the same
files again, and a changed value is found and named."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from npc_sdk.cli import main
from npc_sdk.runtime.vectors import FILES, image_from_text, image_text, make_vectors, replay

VECTORS = Path(__file__).resolve().parents[2] / "spec" / "vectors"


def test_the_python_runtime_replays_every_golden_vector():
    assert replay(VECTORS) == []
    group = json.loads((VECTORS / "group.json").read_text())
    outputs = [o for f in group["frames"] for o in f["outputs"].values()]
    sensors = [s for f in group["frames"] for s in f["sensors"].values()]
    # The group's frames hold what they are there to test: staggered decisions, a wall, a step up.
    assert len(group["decisions"]) == 90 and len(group["decisions"][0]["probs"]) == 3
    rows = [len(d["probs"]) for d in group["decisions"]]
    assert sum(o["decided"] for o in outputs) == sum(rows) and max(rows[1:]) < 3  # one call, the deciders
    assert any(s["touch_wall"] for s in sensors) and any("velocity" in s for s in sensors)
    assert max(o["z"] for o in outputs) == pytest.approx(0.3)
    assert len({o["command"] for o in outputs}) >= 3


def test_the_generator_writes_the_committed_vectors_again(tmp_path):
    written = make_vectors(tmp_path)
    assert sorted(p.stem for p in written) == sorted(FILES)
    for name in ("controller", "observation", "route", "sampling"):  # no model in these: byte-equal
        assert (tmp_path / f"{name}.json").read_bytes() == (VECTORS / f"{name}.json").read_bytes(), name
    new, old = (json.loads((d / "group.json").read_text()) for d in (tmp_path, VECTORS))
    assert new["frames"] == old["frames"] and new["contract"] == old["contract"]
    for a, b in zip(new["decisions"], old["decisions"], strict=True):  # the model's floats, within 1e-6
        for pa, pb in zip(a["probs"], b["probs"], strict=True):
            assert pa == pytest.approx(pb, abs=1e-6)


def test_a_changed_value_is_found_and_named(tmp_path, capsys):
    shutil.copytree(VECTORS, tmp_path, dirs_exist_ok=True)
    doc = json.loads((tmp_path / "controller.json").read_text())
    doc["cases"][0]["ops"][30]["out"]["yaw"] += 1e-6
    (tmp_path / "controller.json").write_text(json.dumps(doc))
    doc = json.loads((tmp_path / "group.json").read_text())
    doc["frames"][40]["outputs"]["2"]["command"] = 4
    (tmp_path / "group.json").write_text(json.dumps(doc))
    errors = replay(tmp_path)
    assert len(errors) == 2
    assert errors[0].startswith(
        "controller.json 'walk, turn, jump forward, jump, idle and back up at 60 Hz' op 30: yaw"
    )
    assert errors[1].startswith("group.json frame 40 NPC 2: command is")
    assert main(["vectors", "--check", "-o", str(tmp_path)]) == 1
    assert "2 mismatches" in capsys.readouterr().out
    (tmp_path / "route.json").write_text("{")
    with pytest.raises(Exception, match=r"route\.json: golden vectors cannot be read"):
        replay(tmp_path)


def test_images_travel_as_900_digits():
    import numpy as np

    img = (np.arange(900) % 9).astype(np.uint8).reshape(30, 30)
    assert image_text(img)[:12] == "012345678012" and (image_from_text(image_text(img)) == img).all()
    with pytest.raises(Exception, match="expected 900 digits"):
        image_from_text("12")
