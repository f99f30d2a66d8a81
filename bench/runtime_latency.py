"""Runtime latency and throughput of the base policy: one core, onnxruntime with one thread.

For batches of 1, 16, 128 and 1000 NPCs it measures, in the same run: a raw onnxruntime
``session.run``, ``OnnxPolicy.run`` (contract and input checks), a whole ``NpcGroup`` decision frame
(observations, the batched run, every controller), and torch eager on the same network. Also: the
per-frame cost of an update with no decision, the decision's own overhead (a decision frame minus a
frame without one, against raw ``session.run``: what deciding adds on top of the level-2 work every
frame does anyway), the decision frame against a host frame that calls raw ``session.run`` on ready
inputs and then updates without deciding (the same work around the network, so the same cache
state: what NpcGroup adds over a host's own loop), and the int8 model's speed and greedy agreement.
Writes bench/results/runtime_latency.json.

    .venv/bin/python bench/runtime_latency.py [--run RUN_DIR]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET = {
    "overhead_pct_batch128": 10.0,
    "decisions_per_s": 5000,
    "one_npc_ms": 1.0,
    "int8_speedup": 1.7,
    "int8_agreement": 0.99,
}


def _best(fn, seconds: float = 1.0) -> float:
    """Best seconds per call over repeated timed blocks (the least disturbed), about ``seconds`` long."""
    fn()
    t = time.perf_counter()
    fn()
    one = max(time.perf_counter() - t, 1e-6)
    number = max(1, int(0.1 / one))
    best = float("inf")
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or best == float("inf"):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t) / number)
    return best


def _due(group, deciding: bool) -> None:
    """Make every NPC of ``group`` decide at its next update, or none (their decision clocks)."""
    for npc in group._npcs.values():
        npc.clock = group.interval if deciding else 0.0


def _train_tiny(tmp: Path) -> Path:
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
    return tmp / "run"


def _row(policy, net, n: int, rng) -> dict:
    """One row: raw onnxruntime, OnnxPolicy, torch and NpcGroup's frames with ``n`` NPCs."""
    import torch

    from npc_sdk.runtime.group import NpcGroup

    visual = (rng.integers(0, 9, (n, 4, 30, 30)) / 8).astype(np.float32)
    linear = rng.uniform(-1, 1, (n, 76)).astype(np.float32)
    feeds = {"visual": visual, "linear": linear}
    raw = _best(lambda f=feeds: policy.session.run(None, f))
    wrapped = _best(lambda v=visual, li=linear: policy.run(v, li))
    tv, tl = torch.from_numpy(visual), torch.from_numpy(linear)

    def eager(tv=tv, tl=tl):
        with torch.no_grad():
            net(tv, tl)

    torch_s = _best(eager)
    group = NpcGroup(policy, stagger=False)
    for k in range(n):
        group.add((5.0 + k % 30, 5.0 + k // 30, 0.0), 0.01 * k, (60.0, 60.0, 0.0))
    codes = rng.integers(0, 9, (30, 30)).astype(np.uint8)
    sensors = {
        i: {"position": (5.0 + i % 30, 5.0 + i // 30, 0.0), "support_height": 0.0, "visual": codes}
        for i in group.ids
    }

    def decision_frame(g=group, s=sensors):
        _due(g, True)  # force a decision frame: what this measures
        g.update(1 / 60, s)

    frame = _best(decision_frame)
    _due(group, False)
    between = _best(lambda g=group, s=sensors: (_due(g, False), g.update(1 / 60, s)))
    # A host that runs the network itself: raw session.run on ready inputs, then the same frame
    # without a decision. Both sides then meet the caches the other work left, as in a game.
    ready = {
        "visual": group._stack.visual[:n].copy(),
        "linear": group._stack.linear[:n].reshape(n, -1).copy(),
    }

    def host_frame(g=group, s=sensors, f=ready):
        policy.session.run(None, f)
        _due(g, False)
        g.update(1 / 60, s)

    host = _best(host_frame)
    native = _native_decision_frame(policy, n, codes)
    return {
        "npcs": n,
        "raw_session_run_us_per_npc": round(raw / n * 1e6, 2),
        "onnxpolicy_run_us_per_npc": round(wrapped / n * 1e6, 2),
        "npcgroup_decision_frame_us_per_npc": round(frame / n * 1e6, 2),
        "torch_eager_us_per_npc": round(torch_s / n * 1e6, 2),
        "npcgroup_frame_without_decision_us_per_npc": round(between / n * 1e6, 2),
        "onnxpolicy_overhead_pct": round((wrapped / raw - 1) * 100, 2),
        "npcgroup_overhead_pct": round((frame / raw - 1) * 100, 2),
        "npcgroup_decision_overhead_pct": round(((frame - between) / raw - 1) * 100, 2),
        "host_raw_frame_us_per_npc": round(host / n * 1e6, 2),
        "npcgroup_overhead_vs_host_raw_pct": round((frame - host) / raw * 100, 2),
        "decisions_per_s": round(n / frame, 1),
        "native_group_decision_frame_us_per_npc": round(native / n * 1e6, 2),
        "native_group_own_us_per_npc": round((native - raw) / n * 1e6, 2),
        "npcgroup_own_us_per_npc": round((frame - raw) / n * 1e6, 2),
    }


def _native_decision_frame(policy, n: int, codes: np.ndarray, seconds: float = 1.0) -> float:
    """Best seconds of a NativeNpcGroup frame in which every NPC decides (the native core through
    ctypes: one call a frame, its onnxruntime backend with one thread)."""
    from npc_sdk.runtime.native_group import NativeNpcGroup

    group = NativeNpcGroup(policy.path)
    for k in range(n):
        group.set_phase(group.add((5.0 + k % 30, 5.0 + k // 30, 0.0), 0.01 * k, (60.0, 60.0, 0.0)), 0.0)
    positions = np.array([(5.0 + k % 30, 5.0 + k // 30, 0.0) for k in range(n)])
    support, images = np.zeros(n), np.repeat(codes[None], n, axis=0)
    best = float("inf")
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or best == float("inf"):
        t = time.perf_counter()
        out = group.update_arrays(1 / 60, positions, support, images=images)
        dt = time.perf_counter() - t
        if out["decided"].all():
            best = min(best, dt)
    group.close()
    return best


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine, write_result

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument(
        "--run", help="a run directory or checkpoint of the base preset (default: a tiny fresh run)"
    )
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "runtime_latency.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import onnxruntime as ort
    import torch

    from npc_sdk.export.onnx import export_policy
    from npc_sdk.runtime.policy import OnnxPolicy
    from npc_sdk.train.checkpoint import build_model, load_checkpoint

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    with tempfile.TemporaryDirectory() as tmp:
        run = Path(args.run) if args.run else _train_tiny(Path(tmp))
        report = export_policy(run, Path(tmp) / "base.onnx")
        int8 = export_policy(run, Path(tmp) / "base.int8.onnx", int8=True)
        report.int8_path, report.int8_agreement = int8.int8_path, int8.int8_agreement
        report.int8_decisive_agreement = int8.int8_decisive_agreement
        policy = OnnxPolicy(report.path, threads=1)
        net = build_model(load_checkpoint(run)).eval()
        rows = [_row(policy, net, n, rng) for n in (1, 16, 128, 1000)]
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = 1
        visual = (rng.integers(0, 9, (128, 4, 30, 30)) / 8).astype(np.float32)
        linear = rng.uniform(-1, 1, (128, 76)).astype(np.float32)
        f32 = ort.InferenceSession(report.path, opts, providers=["CPUExecutionProvider"])
        i8 = ort.InferenceSession(report.int8_path, opts, providers=["CPUExecutionProvider"])
        feeds = {"visual": visual, "linear": linear}
        int8 = {
            "speedup_batch128": round(
                _best(lambda: f32.run(None, feeds)) / _best(lambda: i8.run(None, feeds)), 3
            ),
            "greedy_agreement_held_out_256": report.int8_agreement,
            "greedy_agreement_decisive": report.int8_decisive_agreement,
            "mean_logit_error": report.int8_mean_logit_error,
            "bytes": report.int8_bytes,
            "float_bytes": report.bytes,
        }
    result = {
        "model": str(run) if args.run else "tiny fresh base run",
        "machine": machine(cores_used=1),
        "batches": rows,
        "int8": int8,
        "budget": BUDGET,
    }
    return write_result(args.out, result)


if __name__ == "__main__":
    raise SystemExit(main())
