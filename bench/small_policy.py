"""The compact distilled policy beside the policy it was distilled from: one core, one thread each.

For each model (the teacher and the student, float and int8) it measures a raw onnxruntime
``session.run`` per NPC decision at batches of 1, 16, 128 and 1,000, and the student's cost against the
teacher's measured in the same run (the target: at most 1/8 at batch 128, float). For the float
models, at 128 NPCs: what ``NpcGroup`` (Python) and ``NativeNpcGroup`` (the native core through
ctypes) add per NPC decision over the raw call. And the game's figure: 100 NPCs deciding 10 times a
second (staggered, 60 frames a second) on the native core, policy and controller, as a share of one
core (the target: at most 3 %). Parameters and FLOPs come from each model's metadata
(``model.cost``). Writes bench/results/small_policy.json.

    .venv/bin/python bench/small_policy.py [--teacher npc_sdk/policies/guided.onnx]
        [--student npc_sdk/policies/guided-small.onnx]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BATCHES = (1, 16, 128, 1000)
BUDGET = {"student_cost_ratio_batch128": 1 / 8, "hundred_npcs_core_pct": 3.0, "npcgroup_own_us_128": 25.0}


def _feeds(session, n: int, rng) -> dict[str, np.ndarray]:
    """Inputs of batch ``n`` shaped from the session's own inputs (codes / 8 for the image)."""
    feeds = {}
    for inp in session.get_inputs():
        shape = [n, *inp.shape[1:]]
        if inp.name == "visual":
            feeds[inp.name] = (rng.integers(0, 9, shape) / 8).astype(np.float32)
        else:
            feeds[inp.name] = rng.uniform(-1, 1, shape).astype(np.float32)
    return feeds


def _raw(path: Path, rng, best) -> dict[str, float]:
    import onnxruntime as ort

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = opts.inter_op_num_threads = 1
    session = ort.InferenceSession(str(path), opts, providers=["CPUExecutionProvider"])
    out = {}
    for n in BATCHES:
        feeds = _feeds(session, n, rng)
        out[str(n)] = round(best(lambda f=feeds: session.run(None, f)) / n * 1e6, 2)
    return out


def _positions(n: int) -> np.ndarray:
    return np.array([(5.0 + k % 30, 5.0 + k // 30, 0.0) for k in range(n)])


def _group_own(path: Path, raw_us_128: float, codes: np.ndarray, bench) -> dict[str, float]:
    """NpcGroup's and NativeNpcGroup's decision frames at 128 NPCs, every NPC deciding, less the raw
    call: what each adds per NPC decision."""
    from npc_sdk.runtime.group import NpcGroup
    from npc_sdk.runtime.policy import OnnxPolicy

    best, due, native_frame = bench._best, bench._due, bench._native_decision_frame
    n = 128
    pos = _positions(n)
    policy = OnnxPolicy(path, threads=1)
    group = NpcGroup(policy, stagger=False)
    for k in range(n):
        group.add(tuple(pos[k]), 0.01 * k, (60.0, 60.0, 0.0))
    sensors = {
        i: {"position": tuple(pos[k]), "support_height": 0.0, "visual": codes}
        for k, i in enumerate(group.ids)
    }

    def frame(g=group, s=sensors):
        due(g, True)
        g.update(1 / 60, s)

    python = best(frame) / n * 1e6
    fastest = native_frame(policy, n, codes)  # every NPC deciding, the core through ctypes
    return {
        "npcgroup_decision_frame_us_per_npc": round(python, 2),
        "npcgroup_own_us_per_npc": round(python - raw_us_128, 2),
        "native_decision_frame_us_per_npc": round(fastest / n * 1e6, 2),
        "native_own_us_per_npc": round(fastest / n * 1e6 - raw_us_128, 2),
    }


def _hundred_npcs(path: Path, codes: np.ndarray, repeats: int = 5) -> dict[str, float]:
    """One second of game time, 60 frames, 100 NPCs with the default staggered phases (each decides
    every 0.1 s): the native core's whole frames, policy and controller, best of ``repeats``."""
    from npc_sdk.runtime.native_group import NativeNpcGroup

    n = 100
    group = NativeNpcGroup(path)
    pos = _positions(n)
    for k in range(n):
        group.add(tuple(pos[k]), 0.01 * k, (60.0, 60.0, 0.0))
    support, images = np.zeros(n), np.repeat(codes[None], n, axis=0)
    group.update_arrays(1 / 60, pos, support, images=images)  # the first frame decides for all
    fastest, decisions = float("inf"), 0
    for _ in range(repeats):
        t, decided = time.perf_counter(), 0
        for _ in range(60):
            decided += int(group.update_arrays(1 / 60, pos, support, images=images)["decided"].sum())
        fastest, decisions = min(fastest, time.perf_counter() - t), decided
    group.close()
    return {
        "seconds_per_game_second": round(fastest, 5),
        "core_pct": round(fastest * 100, 3),
        "decisions": decisions,
    }


def _cost(path: Path) -> dict:
    """The model's ``cost`` metadata; for an export older than that key, counted from its network
    spec (``model_cost`` of the spec in its ``model`` metadata: the same count)."""
    import onnx

    meta = {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}
    if "cost" in meta:
        return json.loads(meta["cost"])
    from npc_sdk.train.models import ModelSpec, NavNet, model_cost

    return model_cost(NavNet(ModelSpec(**json.loads(meta["model"]))).eval())


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    import runtime_latency
    from machine import machine, write_result

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--teacher", default=str(ROOT / "npc_sdk" / "policies" / "guided.onnx"))
    ap.add_argument("--student", default=str(ROOT / "npc_sdk" / "policies" / "guided-small.onnx"))
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "small_policy.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    rng = np.random.default_rng(0)
    codes = rng.integers(0, 9, (30, 30)).astype(np.uint8)
    models = {}
    for role, path in (("teacher", Path(args.teacher)), ("student", Path(args.student))):
        int8 = path.with_name(path.stem + ".int8.onnx")
        entry = {
            "path": str(path.relative_to(ROOT) if path.is_relative_to(ROOT) else path),
            "cost": _cost(path),
        }
        entry["raw_us_per_npc"] = _raw(path, rng, runtime_latency._best)
        if int8.exists():
            entry["int8_raw_us_per_npc"] = _raw(int8, rng, runtime_latency._best)
        entry.update(_group_own(path, entry["raw_us_per_npc"]["128"], codes, runtime_latency))
        entry["hundred_npcs_native"] = _hundred_npcs(path, codes)
        models[role] = entry
    t, s = models["teacher"]["raw_us_per_npc"], models["student"]["raw_us_per_npc"]
    result = {
        "machine": machine(cores_used=1),
        "models": models,
        "student_cost_ratio": {n: round(s[n] / t[n], 4) for n in t},
        "budget": BUDGET,
    }
    return write_result(args.out, result)


if __name__ == "__main__":
    raise SystemExit(main())
