"""Eq. 2 as spec/reward.md states it: the worked table of the spec is recomputed here."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from npc_sdk.errors import InputError
from npc_sdk.runtime.contract import DEFAULT_ALPHA
from npc_sdk.runtime.reward import ProgressReward, touches_goal

SPEC = Path(__file__).resolve().parents[2] / "spec" / "reward.md"


def _worked_rows():
    text = SPEC.read_text()
    section = text.split("## Worked numbers", 1)[1].split("##", 1)[0]
    d0 = float(re.search(r"D_0 = ([\d.]+) m", section).group(1))
    alpha = float(re.search(r"α = ([\d.]+)", section).group(1))
    rows = []
    for line in section.splitlines():
        cells = [c.strip().replace("−", "-") for c in line.strip().strip("|").split("|")]
        if len(cells) == 6 and cells[0].isdigit():
            rows.append(tuple(float(c) for c in cells[1:]))
    return d0, alpha, rows


def test_spec_worked_numbers():
    d0, alpha, rows = _worked_rows()
    assert alpha == DEFAULT_ALPHA
    assert len(rows) == 5
    r = ProgressReward(alpha)
    r.reset(d0)
    total = 0.0
    for distance, best_before, progress, touched, expected in rows:
        assert r.best == pytest.approx(best_before)
        got = r.step(distance, bool(touched))
        assert got == pytest.approx(expected, abs=1e-9)
        assert max(best_before - distance, 0) == pytest.approx(progress)
        total += got
    assert total == pytest.approx(109.35)


def test_progress_only_beyond_the_best_distance():
    r = ProgressReward(0.0)
    r.reset(5.0)
    assert r.step(6.0, False) == 0.0
    assert r.step(5.5, False) == 0.0  # back, but not beyond the best (5.0)
    assert r.step(4.0, False) == pytest.approx(1.0)


def test_reward_errors():
    with pytest.raises(InputError, match="before reset"):
        ProgressReward().step(1.0, False)
    r = ProgressReward()
    with pytest.raises(InputError, match="goal distance is nan"):
        r.reset(math.nan)
    with pytest.raises(InputError, match="alpha"):
        ProgressReward(-1.0)


def test_touch_geometry():
    assert touches_goal((0.7, 0.0, 0.0), (0.0, 0.0, 0.0), 0.3, 1.8)  # 0.7 <= 0.5 + 0.3
    assert not touches_goal((0.9, 0.0, 0.0), (0.0, 0.0, 0.0), 0.3, 1.8)
    assert not touches_goal((0.0, 0.0, 1.2), (0.0, 0.0, 0.0), 0.3, 1.8)  # feet above the 1 m goal
    assert touches_goal((0.0, 0.0, -1.0), (0.0, 0.0, 0.0), 0.3, 1.8)  # head reaches the goal's base
    assert not touches_goal((0.0, 0.0, -2.0), (0.0, 0.0, 0.0), 0.3, 1.8)
