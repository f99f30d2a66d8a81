"""The native core against the Python runtime: one core, onnxruntime with one thread.

For 1, 128 and 1,000 NPCs driven by the shipped route-guided policy it measures, in the same run:

- the level-2 frame (an ``update`` without a decision: sensors checked, every controller and
  animation player stepped) per NPC, in ``libnpc_sdk.so``'s native core (``npc_update`` through cffi
  in ABI mode, one call a frame) and in ``NpcGroup``;
- the decision frame (every NPC deciding: phases 0, no stagger; ``bench/stagger.py`` times the
  staggered frames) of the native core on its onnxruntime backend (``npc_group_create``: the C
  library of the onnxruntime wheel) against a raw ``session.run`` of the same model on the same
  batch: what the core adds to the network (observations, stacks, sampling, the frame's level 2).

Each figure is the best of many timed repeats (the least disturbed). Writes bench/results/native.json.

    .venv/bin/python bench/native.py
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET = {"level2_us_per_npc": 1.0, "decision_overhead_pct_batch128": 5.0}


def _cycles(update, due, seconds: float) -> tuple[float, float]:
    """(best decision frame, best frame without one) in seconds, over frames run for ``seconds``."""
    decision, between = float("inf"), float("inf")
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or decision == float("inf") or between == float("inf"):
        deciding = due()
        t = time.perf_counter()
        update(deciding)
        dt = time.perf_counter() - t
        if deciding:
            decision = min(decision, dt)
        else:
            between = min(between, dt)
    return decision, between


def _measure(ffi, lib, model, policy, raw_session, n: int, rng, seconds: float) -> dict:
    """One row: the native core, the Python runtime and raw onnxruntime with ``n`` NPCs."""
    from npc_sdk.runtime import NpcGroup

    c = policy.contract
    codes = rng.integers(0, 9, (n, 30, 30)).astype(np.uint8)
    starts = [(5.0 + k % 30, 5.0 + k // 30, 0.0) for k in range(n)]
    goal = (60.0, 60.0, 0.0)

    # The native core on its onnxruntime backend.
    out = ffi.new("npc_group **")
    assert lib.npc_group_create(str(model).encode(), 0, 0, out) == 0, ffi.string(lib.npc_last_error())
    group = ffi.gc(out[0], lib.npc_group_destroy)
    ids = ffi.new("int32_t[]", n)
    idp = ffi.new("int32_t *")
    for k, p in enumerate(starts):
        assert lib.npc_add(group, *p, 0.01 * k, *goal, idp) == 0
        ids[k] = idp[0]
        assert lib.npc_set_phase(group, idp[0], 0.0) == 0  # every NPC decides on one frame

    sensors = ffi.new("npc_sensors[]", n)
    outs = ffi.new("npc_output[]", n)
    images = [ffi.from_buffer("uint8_t[]", codes[k]) for k in range(n)]
    for k, p in enumerate(starts):
        sensors[k].x, sensors[k].y, sensors[k].z = p
        sensors[k].support_height = 0.0
    due_out = ffi.new("int32_t *")

    def native_due(g=group, d=due_out):
        lib.npc_decision_due(g, d)
        return bool(d[0])

    def native_update(deciding, g=group, s=sensors, o=outs, i=ids, im=images, n=n):
        for k in range(n) if deciding else ():
            s[k].visual = im[k]
        rc = lib.npc_update(g, 1 / 60, n, i, s, o)
        if deciding:
            for k in range(n):
                s[k].visual = ffi.NULL
        assert rc == 0

    native_decision, native_between = _cycles(native_update, native_due, seconds)

    # The Python runtime.
    py = NpcGroup(policy, greedy=False, seed=0, stagger=False)
    for k, p in enumerate(starts):
        py.add(p, 0.01 * k, goal)
    plain = {i: {"position": starts[k], "support_height": 0.0} for k, i in enumerate(py.ids)}
    seeing = {i: {**plain[i], "visual": codes[k]} for k, i in enumerate(py.ids)}

    def py_update(deciding, g=py, seeing=seeing, plain=plain):
        g.update(1 / 60, seeing if deciding else plain)

    _, py_between = _cycles(py_update, py.decision_due, seconds)

    # Raw onnxruntime on the same batch.
    feeds = {
        "visual": (rng.integers(0, 9, (n, c.frame_stack, 30, 30)) / 8).astype(np.float32),
        "linear": rng.uniform(-1, 1, (n, c.frame_stack * c.linear_size)).astype(np.float32),
    }
    raw = float("inf")
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        t = time.perf_counter()
        raw_session.run(["probs"], feeds)
        raw = min(raw, time.perf_counter() - t)
    row = {
        "npcs": n,
        "native_level2_us_per_npc": round(native_between / n * 1e6, 3),
        "python_level2_us_per_npc": round(py_between / n * 1e6, 3),
        "level2_speedup": round(py_between / native_between, 1),
        "native_decision_frame_ms": round(native_decision * 1e3, 3),
        "raw_session_run_ms": round(raw * 1e3, 3),
        "decision_overhead_pct": round((native_decision - raw) / raw * 100, 1),
    }
    print(json.dumps(row))
    del group
    return row


def main() -> int:
    sys.path.insert(0, str(Path(__file__).parent))
    from machine import machine

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=3.0, help="timed seconds per measurement")
    ap.add_argument("--out", default=str(Path(__file__).parent / "results" / "native.json"))
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    import cffi
    import onnxruntime as ort

    from npc_sdk.io import atomic_write_text
    from npc_sdk.native import build, cdef, onnxruntime_library
    from npc_sdk.policies import policy_path
    from npc_sdk.runtime import OnnxPolicy

    os.environ["NPC_ONNXRUNTIME"] = str(onnxruntime_library())
    ffi = cffi.FFI()
    ffi.cdef(cdef())
    rng = np.random.default_rng(0)
    model = policy_path()
    policy = OnnxPolicy(model, threads=1)
    options = ort.SessionOptions()
    options.intra_op_num_threads = options.inter_op_num_threads = 1
    raw_session = ort.InferenceSession(str(model), options, providers=["CPUExecutionProvider"])
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        lib = ffi.dlopen(str(build(tmp)))
        for n in (1, 128, 1000):
            rows.append(_measure(ffi, lib, model, policy, raw_session, n, rng, args.seconds))
    result = {
        "command": ".venv/bin/python bench/native.py",
        "machine": machine(cores_used=1),
        "budget": BUDGET,
        "rows": rows,
    }
    atomic_write_text(Path(args.out), json.dumps(result, indent=2) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
