"""Runtime throughput of the base policy, pinned to one core, onnxruntime with one thread.

Measures: the overhead of OnnxPolicy.run (contract and input checks) over a raw session.run at batch
128; policy decisions per second through NpcGroup (observation building, batched run, controllers)
for 128 NPCs; the latency of one NPC's decision. Writes bench/results/runtime_throughput.json.

    .venv/bin/python bench/runtime_throughput.py [--model policy.onnx]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET = {"overhead_pct_batch128": 10.0, "decisions_per_s": 5000, "one_npc_ms": 1.0}


def _best(fn, repeat: int = 7, number: int = 10) -> float:
    """Best mean seconds per call over ``repeat`` runs of ``number`` calls (the least disturbed)."""
    fn()
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


def _base_model(tmp: Path) -> Path:
    from npc_sdk.export.onnx import export_policy
    from npc_sdk.train.config import load_config
    from npc_sdk.train.trainer import train

    config = load_config(
        None,
        "base",
        {
            "env": {"scene": "playground", "max_decisions": 20},
            "curriculum": {"max_episodes": 2},
            "a3c": {"workers": 1},
        },
    )
    train(config, tmp / "run", progress=False)
    return Path(export_policy(tmp / "run", tmp / "base.onnx").path)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", help="an exported base policy (default: export a freshly initialised one)")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "runtime_throughput.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    from npc_sdk.io import atomic_write_text
    from npc_sdk.runtime.group import NpcGroup
    from npc_sdk.runtime.policy import OnnxPolicy

    with tempfile.TemporaryDirectory() as tmp:
        model = Path(args.model) if args.model else _base_model(Path(tmp))
        policy = OnnxPolicy(model, threads=1)
        rng = np.random.default_rng(0)
        n = 128
        visual = (rng.integers(0, 9, (n, 4, 30, 30)) / 8).astype(np.float32)
        linear = rng.uniform(-1, 1, (n, 76)).astype(np.float32)
        feeds = {"visual": visual, "linear": linear}
        raw = _best(lambda: policy.session.run(None, feeds))
        wrapped = _best(lambda: policy.run(visual, linear))

        group = NpcGroup(policy)
        for k in range(n):
            group.add((5.0 + k % 10, 5.0 + k // 10, 0.0), 0.1 * k, (20.0, 20.0, 0.0))
        codes = rng.integers(0, 9, (30, 30)).astype(np.uint8)
        sensors = {
            i: {"position": (5.0 + i % 10, 5.0 + i // 10, 0.0), "support_height": 0.0, "visual": codes}
            for i in group.ids
        }

        def decide_frame():
            group._clock = group.interval  # force a decision frame: what this measures
            group.update(1 / 60, sensors)

        decision = _best(decide_frame, repeat=5, number=5)
        between = _best(lambda: group.update(1 / 60, sensors), repeat=5, number=5)
        one = NpcGroup(policy)
        one.add((5.0, 5.0, 0.0), 0.0, (20.0, 20.0, 0.0))
        s1 = {0: sensors[0]}

        def one_decision():
            one._clock = one.interval
            one.update(1 / 60, s1)

        single = _best(one_decision, repeat=7, number=50)
    result = {
        "model": str(model) if args.model else "freshly initialised base policy",
        "raw_session_run_batch128_ms": round(raw * 1e3, 3),
        "onnxpolicy_run_batch128_ms": round(wrapped * 1e3, 3),
        "overhead_pct_batch128": round((wrapped / raw - 1) * 100, 2),
        "npcgroup_decision_frame_128_npcs_ms": round(decision * 1e3, 3),
        "decisions_per_s": round(n / decision, 1),
        "npcgroup_frame_between_decisions_128_npcs_ms": round(between * 1e3, 3),
        "one_npc_decision_frame_ms": round(single * 1e3, 3),
        "budget": BUDGET,
    }
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
