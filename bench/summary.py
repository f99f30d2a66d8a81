"""One table of every benchmark's latest figures, from bench/results/*.json (written by `make bench`).

Prints Markdown (the summary table of docs/benchmarks.md) and writes bench/results/summary.json. With
``--write docs/benchmarks.md`` it also fills that page's summary, simulation and runtime tables
(between their ``<!-- name -->`` markers), so the page and the JSON cannot disagree.

    .venv/bin/python bench/summary.py [--write docs/benchmarks.md]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

RESULTS = Path(__file__).parent / "results"


def _load(name: str) -> dict | None:
    p = RESULTS / name
    return json.loads(p.read_text()) if p.exists() else None


def _cmd(result: dict, default: str) -> str:
    """The command that wrote ``result`` (as recorded), relative to the project root."""
    recorded = result.get("command") or result.get("machine", {}).get("command")
    return recorded.removeprefix(".venv/bin/python ") if recorded else default


def _sensing_rows() -> list[tuple[str, str, str, str]]:
    """The rows of bench/native_sensing.py, when its results are in."""
    out = []
    ns = _load("native_sensing.json")
    if ns:
        cmd, im = _cmd(ns, "bench/native_sensing.py"), ns["image"]
        by_n = {r["npcs"]: r for r in ns["rows"]}
        out.append(
            ("native core: 30 x 30 image from the level file (numba caster beside it)",
             f"{im['native_image_us']:.1f} µs ({im['numba_image_us']:.1f} µs)", f"<= {ns['budget']['native_image_us']} µs", cmd)
        )  # fmt: skip
        for n in (1, 128, 1000):
            if n in by_n:
                r = by_n[n]
                out.append(
                    (f"native core sensing itself: whole NPC per decision, {n} NPCs (host casting with numba)",
                     f"{r['core_sensing_us_per_npc']:,.0f} µs ({r['host_numba_sensing_us_per_npc']:,.0f} µs)", "(lower)", cmd)
                )  # fmt: skip
    return out


def _small_policy_rows() -> list[tuple[str, str, str, str]]:
    """The rows of bench/small_policy.py (the compact distilled policy beside its teacher)."""
    sp = _load("small_policy.json")
    if not sp:
        return []
    cmd, b = _cmd(sp, "bench/small_policy.py"), sp["budget"]
    s = sp["models"]["student"]
    return [
        ("compact policy: cost per decision against its teacher's, batch 128 (float, one core)",
         f"{sp['student_cost_ratio']['128']:.3f}", f"<= {b['student_cost_ratio_batch128']:.3f}", cmd),
        ("compact policy: 100 NPCs deciding 10 times a second, native core, policy + controller",
         f"{s['hundred_npcs_native']['core_pct']:.2f} % of a core", f"<= {b['hundred_npcs_core_pct']} %", cmd),
        ("compact policy: NpcGroup's own cost per NPC decision over the raw call, 128 NPCs (NativeNpcGroup)",
         f"{s['npcgroup_own_us_per_npc']:.1f} µs ({s['native_own_us_per_npc']:.1f} µs)",
         f"<= {b['npcgroup_own_us_128']} µs", cmd),
    ]  # fmt: skip


def small_block() -> str | None:
    """The table of docs/benchmarks.md's compact-policy section."""
    sp = _load("small_policy.json")
    if not sp:
        return None
    m = sp["machine"]
    t, s = sp["models"]["teacher"], sp["models"]["student"]
    lines = [
        f"`{_cmd(sp, 'bench/small_policy.py')}`, {_when(m)} (`bench/results/small_policy.json`). Raw "
        "onnxruntime `session.run`, one thread, µs per NPC decision:",
        "",
        "| NPCs | teacher float | teacher int8 | compact float | compact int8 | compact / teacher (float) |",
        "|---|---|---|---|---|---|",
    ]
    for n in t["raw_us_per_npc"]:
        cells = [
            f"{e[key][n]:,.1f}" if key in e else "—"
            for e, key in ((t, "raw_us_per_npc"), (t, "int8_raw_us_per_npc"), (s, "raw_us_per_npc"), (s, "int8_raw_us_per_npc"))
        ]  # fmt: skip
        lines.append(f"| {int(n):,} | {' | '.join(cells)} | {sp['student_cost_ratio'][n]:.3f} |")
    lines += [
        "",
        "| per model | teacher | compact |",
        "|---|---|---|",
        f"| parameters / MFLOP a decision | {t['cost']['parameters']:,} / {t['cost']['flops'] / 1e6:.2f} | "
        f"{s['cost']['parameters']:,} / {s['cost']['flops'] / 1e6:.2f} |",
        f"| NpcGroup decision frame, 128 NPCs (µs per NPC) | {t['npcgroup_decision_frame_us_per_npc']:.1f} | "
        f"{s['npcgroup_decision_frame_us_per_npc']:.1f} |",
        f"| NpcGroup's own cost over the raw call, 128 NPCs (µs per NPC) | {t['npcgroup_own_us_per_npc']:.1f} | "
        f"{s['npcgroup_own_us_per_npc']:.1f} |",
        f"| NativeNpcGroup decision frame, 128 NPCs (µs per NPC) | {t['native_decision_frame_us_per_npc']:.1f} | "
        f"{s['native_decision_frame_us_per_npc']:.1f} |",
        f"| NativeNpcGroup's own cost over the raw call, 128 NPCs (µs per NPC) | {t['native_own_us_per_npc']:.1f} | "
        f"{s['native_own_us_per_npc']:.1f} |",
        f"| 100 NPCs deciding 10 times a second, native core: share of one core | "
        f"{t['hundred_npcs_native']['core_pct']:.2f} % | {s['hundred_npcs_native']['core_pct']:.2f} % |",
    ]
    return "\n".join(lines)


def rows() -> list[tuple[str, str, str, str]]:
    """(figure, measured, budget, command) rows of the benchmarks that have results."""
    out = []
    sim = _load("sim_throughput.json")
    if sim:
        b, cmd = sim["budget"], _cmd(sim, "bench/sim_throughput.py")
        out += [
            ("env decisions/s (city, one core)", f"{sim['env_decisions_per_s']:,.0f}", f">= {b['decisions_per_s']:,}", cmd),
            ("30 x 30 ray-cast image", f"{sim['us_per_image']:.1f} µs", f"<= {b['us_per_image']} µs", cmd),
            ("layered heightfield", f"{sim['world_heightfield_mb']:.1f} MB", f"<= {b['world_mb']} MB", cmd),
            ("world build from the scene", f"{sim['world_build_s']:.2f} s", f"<= {b['world_build_s']} s", cmd),
        ]  # fmt: skip
    rt = _load("runtime_latency.json")
    if rt:
        b, cmd = rt["budget"], _cmd(rt, "bench/runtime_latency.py --run RUN")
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
    st = _load("stagger.json")
    if st:
        cmd = f"bench/stagger.py --npcs {st['npcs']} --seconds {st['frames'] // 60}"
        for core in ("python", "native"):
            one, spread = st[f"{core}_one_frame"], st[f"{core}_staggered"]
            out.append((
                f"staggered decisions: worst host frame of {st['npcs']} NPCs, {core} (one frame -> staggered)",
                f"{one['worst_frame_ms']:.1f} -> {spread['worst_frame_ms']:.1f} ms ({st[f'{core}_worst_frame_ratio']}x)",
                "(lower)", cmd,
            ))  # fmt: skip
    nat = _load("native.json")
    if nat:
        b, cmd = nat["budget"], _cmd(nat, "bench/native.py --seconds 4")
        by_n = {r["npcs"]: r for r in nat["rows"]}
        r128 = by_n.get(128)
        if r128:
            out += [
                ("native core: level-2 frame per NPC, 128 NPCs", f"{r128['native_level2_us_per_npc']:.3f} µs",
                 f"<= {b['level2_us_per_npc']} µs", cmd),
                ("native core: decision overhead over session.run, 128 NPCs", f"{r128['decision_overhead_pct']:+.1f} %",
                 f"<= {b['decision_overhead_pct_batch128']} %", cmd),
            ]  # fmt: skip
    out += _sensing_rows()
    out += _small_policy_rows()
    rs = _load("ray_scaling.json")
    if rs:
        cmd = _cmd(rs, "bench/ray_scaling.py")
        for r in rs.get("runs", []):
            if r["backend"] == "ray":
                out.append(
                    (f"Ray backend decisions/s against local, {r['workers']} worker(s)",
                     f"{r['vs_local']:.2f}x", "(2 cores: actors and learner share them)", cmd)
                )  # fmt: skip
        lc = rs.get("learner", {})
        for preset, by_density in lc.get("presets", {}).items():
            for density, e in by_density.items():
                sent = "whole gradients" if float(density) == 1 else f"gradient density {density}"
                out.append(
                    (f"Ray learner capacity, {preset} network, {sent}: worker-equivalents on its own core "
                     "(on 2 cores shared with 64 synthetic actors)",
                     f"{e['worker_equivalents']:,.1f} ({e['shared_cores_worker_equivalents']:,.1f})",
                     f">= {rs['budget']['guided_worker_equivalents']}" if preset == "guided" else "", cmd)
                )  # fmt: skip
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


def _when(m: dict) -> str:
    load = m.get("load_average")
    return (
        f"{m.get('date', 'date not recorded')}, load average {load}"
        if load is not None
        else m.get("date", "")
    )


def sim_block() -> str | None:
    """The reference simulation's table, from sim_throughput.json."""
    sim = _load("sim_throughput.json")
    if not sim:
        return None
    b, m = sim["budget"], sim["machine"]
    guided = sim.get("env_decisions_per_s_guided")
    rows = [
        ("env decisions/s, one env, all sensors, steady state (6 ticks of 1/60 s each)",
         f"{sim['env_decisions_per_s']:,.0f}", f">= {b['decisions_per_s']:,}"),
        ("env decisions/s with easy-task resets included", f"{sim['env_decisions_per_s_easy_with_resets']:,.0f}", ""),
        ("route-guided env decisions/s (3 props, random commands)", "" if guided is None else f"{guided:,.0f}", ""),
        ("30 x 30 ray-cast image, random street poses, goal in view", f"{sim['us_per_image']:.1f} µs",
         f"<= {b['us_per_image']} µs"),
        ("layered heightfield in memory", f"{sim['world_heightfield_mb']:.1f} MB", f"<= {b['world_mb']} MB"),
        ("heightfield build from the scene (warm numba cache)", f"{sim['world_build_s']:.3f} s", f"<= {b['world_build_s']} s"),
        ("heightfield load from the on-disk cache (memory-mapped)", f"{sim['world_load_from_cache_s']:.4f} s", ""),
        ("pymunk faces of the scene", f"{sim['world_faces']:,}", ""),
    ]  # fmt: skip
    lines = [
        f"`{m.get('command', '.venv/bin/python bench/sim_throughput.py')}`, scene `{sim['scene']}`, "
        f"{_when(m)} (`bench/results/sim_throughput.json`):",
        "",
        "| figure | measured | budget |",
        "|---|---|---|",
        *(f"| {a} | {v} | {c} |" for a, v, c in rows),
    ]
    return "\n".join(lines)


def runtime_block() -> str | None:
    """The runtime's table, from runtime_latency.json."""
    rt = _load("runtime_latency.json")
    if not rt:
        return None
    m = rt["machine"]
    lines = [
        f"`{m.get('command', '.venv/bin/python bench/runtime_latency.py')}`, model: {rt['model']}, {_when(m)} "
        "(`bench/results/runtime_latency.json`). µs per NPC:",
        "",
        "| NPCs | raw `session.run` | `OnnxPolicy.run` | decision frame | frame, no decision | host frame "
        "| decision overhead | vs host frame | decisions/s | torch eager |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rt["batches"]:
        lines.append(
            f"| {r['npcs']} | {r['raw_session_run_us_per_npc']:.0f} | {r['onnxpolicy_run_us_per_npc']:.0f} "
            f"| {r['npcgroup_decision_frame_us_per_npc']:.0f} | {r['npcgroup_frame_without_decision_us_per_npc']:.1f} "
            f"| {r['host_raw_frame_us_per_npc']:.0f} | {r['npcgroup_decision_overhead_pct']:+.1f} % "
            f"| {r['npcgroup_overhead_vs_host_raw_pct']:+.1f} % | {r['decisions_per_s']:,.0f} "
            f"| {r['torch_eager_us_per_npc']:.0f} |"
        )
    i8, b = rt["int8"], rt["budget"]
    agree = i8.get("greedy_agreement_held_out_256", i8.get("greedy_agreement_random_256"))
    lines += [
        "",
        f"int8 on the same model: {i8['speedup_batch128']:.2f}x faster at batch 128, greedy agreement "
        f"{agree:.3f} (budgets: {b['int8_speedup']}x, {b['int8_agreement']}). Other budgets: overhead at "
        f"most {b['overhead_pct_batch128']} % over raw `session.run` at batch 128, at least "
        f"{b['decisions_per_s']:,} decisions/s per core, a single NPC's decision within {b['one_npc_ms']} ms.",
    ]
    return "\n".join(lines)


def ray_block() -> str | None:
    """The Ray backend's tables, from ray_scaling.json: throughput, then the learner's capacity."""
    rs = _load("ray_scaling.json")
    if not rs:
        return None
    lines: list[str] = []
    if "runs" in rs:
        lines += [
            f"`{rs['command']}`, {_when(rs['machine'])} (`bench/results/ray_scaling.json`); steady state "
            f"after {rs['warmup']:.0f} s of each {rs['seconds_per_run']:.0f} s run, base preset, the city's "
            "easy tasks:",
            "",
            "| backend | workers | decisions/s | episodes/min | Ray against local |",
            "|---|---|---|---|---|",
        ]
        for r in rs["runs"]:
            vs = f"{r['vs_local']:.2f}x" if "vs_local" in r else ""
            lines.append(
                f"| {r['backend']} | {r['workers']} | {r['decisions_per_s']:,.0f} | {r['episodes_per_min']:.1f} "
                f"| {vs} |"
            )
    le = rs.get("learner")
    if le:
        cells = [(p, d, e) for p, by in le["presets"].items() for d, e in by.items()]
        head = [f"{p}, {'whole' if float(d) == 1 else f'density {d}'}" for p, d, _ in cells]
        lines += [
            "",
            f"The learner's capacity: `{le['command']}`, {_when(le['machine'])}; synthetic actors replaying "
            f"a real worker's gradient {le['speedup']:g} times faster than it makes one, the real learner loop "
            "absorbing them (gradients absorbed/s on the 2 shared cores, per optimizer step in brackets, and the "
            "learner process's CPU per gradient):",
            "",
            "| synthetic actors | " + " | ".join(head) + " |",
            "|---|" + "---|" * len(cells),
        ]
        for i, row in enumerate(cells[0][2]["rows"]):
            values = [e["rows"][i] for _, _, e in cells]
            lines.append(
                f"| {row['actors']} | "
                + " | ".join(
                    f"{v['absorbed_per_s']:,.0f} ({v['mean_gradients_per_step']:g}), "
                    f"{v['learner_cpu_ms_per_gradient']:.2f} ms"
                    for v in values
                )
                + " |"
            )
        summary_rows = (
            ("gradient sent", lambda e: f"{e['gradient_mb']:g} MB"),
            ("one real worker, gradients/s", lambda e: f"{e['worker_gradients_per_s']:.1f}"),
            (
                "learner CPU per gradient, at its best",
                lambda e: f"{1000 / e['capacity_gradients_per_s']:.2f} ms",
            ),
            (
                "**worker-equivalents, the learner's own core**",
                lambda e: f"**{e['worker_equivalents']:,.1f}**",
            ),
            (
                "worker-equivalents, 2 cores shared with the actors",
                lambda e: f"{e['shared_cores_worker_equivalents']:,.1f}",
            ),
        )
        for name, cell in summary_rows:
            lines.append(f"| {name} | " + " | ".join(cell(e) for _, _, e in cells) + " |")
    return "\n".join(lines)


def write_blocks(doc: Path, blocks: dict[str, str]) -> None:
    """Replace what stands between ``<!-- name -->`` and ``<!-- /name -->`` in ``doc`` by each block."""
    text = doc.read_text()
    for name, block in blocks.items():
        head, tail = f"<!-- {name} -->", f"<!-- /{name} -->"
        if head not in text or tail not in text:
            raise SystemExit(f"{doc}: markers {head} ... {tail} not found")
        before, rest = text.split(head, 1)
        _, after = rest.split(tail, 1)
        text = f"{before}{head}\n{block}\n{tail}{after}"
    tmp = doc.with_name(doc.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(doc)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--write", metavar="DOC", help="also fill the marked tables of DOC (docs/benchmarks.md)")
    args = ap.parse_args()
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
    if args.write:
        blocks = {"summary": text, "sim": sim_block(), "runtime": runtime_block(), "ray": ray_block()}
        blocks["small"] = small_block()
        write_blocks(Path(args.write), {k: v for k, v in blocks.items() if v is not None})
        print(f"wrote the tables of {args.write}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
