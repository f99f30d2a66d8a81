"""One table of every benchmark's latest figures, from bench/results/*.json (written by `make bench`).

Prints Markdown (the summary table of docs/benchmarks.md) and writes bench/results/summary.json.

    .venv/bin/python bench/summary.py
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def _load(name: str) -> dict | None:
    p = RESULTS / name
    return json.loads(p.read_text()) if p.exists() else None


def rows() -> list[tuple[str, str, str, str]]:
    """(figure, measured, budget, command) rows of the benchmarks that have results."""
    out = []
    sim = _load("sim_throughput.json")
    if sim:
        b, cmd = sim["budget"], "bench/sim_throughput.py"
        out += [
            ("env decisions/s (city, one core)", f"{sim['env_decisions_per_s']:,.0f}", f">= {b['decisions_per_s']:,}", cmd),
            ("30 x 30 ray-cast image", f"{sim['us_per_image']:.1f} µs", f"<= {b['us_per_image']} µs", cmd),
            ("layered heightfield", f"{sim['world_heightfield_mb']:.1f} MB", f"<= {b['world_mb']} MB", cmd),
            ("world build from the scene", f"{sim['world_build_s']:.2f} s", f"<= {b['world_build_s']} s", cmd),
        ]  # fmt: skip
    rt = _load("runtime_latency.json")
    if rt:
        b, cmd = rt["budget"], "bench/runtime_latency.py --run RUN"
        by_n = {r["npcs"]: r for r in rt["batches"]}
        r128 = by_n.get(128)
        if r128:
            out += [
                ("OnnxPolicy.run overhead over session.run, 128 NPCs", f"{r128['onnxpolicy_overhead_pct']:+.1f} %",
                 f"<= {b['overhead_pct_batch128']} %", cmd),
                ("NpcGroup decision overhead (decision frame − frame without), 128 NPCs",
                 f"{r128.get('npcgroup_decision_overhead_pct', float('nan')):+.1f} %", f"<= {b['overhead_pct_batch128']} %", cmd),
                ("NpcGroup decision frame − host frame with raw session.run (same caches), 128 NPCs",
                 f"{r128.get('npcgroup_overhead_vs_host_raw_pct', float('nan')):+.1f} %", f"<= {b['overhead_pct_batch128']} %", cmd),
                ("whole NpcGroup decision frame over session.run, 128 NPCs", f"{r128['npcgroup_overhead_pct']:+.1f} %",
                 "(level 2 included)", cmd),
                ("decisions/s per core, 128 NPCs", f"{r128['decisions_per_s']:,.0f}", f">= {b['decisions_per_s']:,}", cmd),
            ]  # fmt: skip
        if 1 in by_n:
            one = by_n[1]["npcgroup_decision_frame_us_per_npc"] / 1000
            out.append(("one NPC decision frame", f"{one:.2f} ms", f"<= {b['one_npc_ms']} ms", cmd))
        i8 = rt["int8"]
        out.append(
            (
                "int8 speed-up, batch 128 / greedy agreement",
                f"{i8['speedup_batch128']:.2f}x / {i8.get('greedy_agreement_held_out_256', i8.get('greedy_agreement_random_256')):.3f}",
                f">= {b['int8_speedup']}x / >= {b['int8_agreement']}",
                cmd,
            )
        )  # fmt: skip
    ic = _load("imitation_ceiling.json")
    if ic:
        last = ic["rounds"][-1]
        out.append(
            (
                f"imitation of A* (diagnostic): hard success after {last['round']} DAgger rounds, sampling / greedy",
                f"{last['sampled']['success']:.1%} / {last['greedy']['success']:.1%}",
                "(A3C's ceiling to beat)",
                "bench/imitation_ceiling.py",
            )
        )
    il = _load("imitation_limits.json")
    if il:
        temps = " / ".join(f"{v:.1%}" for v in il["temperatures"].values())
        at = il["limit"]["success_at"]
        out.append(
            (
                f"imitation (diagnostic): hard success at temperature {' / '.join(il['temperatures'])}; "
                f"without time limit at 500 / {max(at, key=int)} decisions",
                f"{temps}; {at.get('500', float('nan')):.1%} / {at[max(at, key=int)]:.1%}",
                "(what holds it back)",
                "bench/imitation_limits.py CKPT",
            )
        )
        an = il.get("anatomy")
        if an:
            kinds, view = an["failure_kinds"], an["climb_start_in_view_mean"]
            out.append(
                (
                    "imitation (diagnostic): failures that never climbed / climbed part way / reached the "
                    "goal's level; A*'s climb start in view, successes / failures",
                    f"{kinds.get('never_climbed', 0)} / {kinds.get('partial', 0)} / "
                    f"{kinds.get('reached_goal_level', 0)}; {view['success']:.0%} / {view['failure']:.0%}",
                    "(where it fails)",
                    "bench/imitation_limits.py CKPT",
                )
            )
    tr = _load("train_to_success/train_to_success.json")
    if tr:
        cmd = "bench/train_to_success.py --minutes M (resumable)"
        to90 = tr["episodes_to_90pct_hard"]
        out += [
            ("training: episodes to 50 % easy", str(tr["episodes_to_50pct_easy"]), "", cmd),
            ("training: episodes to 90 % hard", "not reached" if to90 is None else f"{to90:,}", "<= 3,000 (paper: 6,000)", cmd),
            ("training: run so far", f"{tr['episodes']:,} episodes, {tr['wall_clock_min']} min, stage {tr['stage']}, "
             f"moving average {tr['final_success_moving_average']}", "<= 30 min", cmd),
        ]  # fmt: skip
    return out


def main() -> int:
    table = rows()
    if not table:
        print("no results yet: run `make bench`", file=sys.stderr)
        return 1
    lines = ["| figure | measured | budget | command |", "|---|---|---|---|"]
    lines += [f"| {a} | {b} | {c} | `{d}` |" for a, b, c, d in table]
    text = "\n".join(lines)
    (RESULTS / "summary.json").write_text(
        json.dumps(
            [dict(zip(("figure", "measured", "budget", "command"), r, strict=True)) for r in table], indent=2
        )
        + "\n"
    )
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
