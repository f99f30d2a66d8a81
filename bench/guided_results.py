"""The guided-navigation table of docs/results.md: the route-guided policy against A* on the same episodes.

Every figure comes from ``npc-sdk eval`` (the command is printed beside it): the policy, A* on the same
stale route (``--agent astar-stale``: it plans on the scene as baked, blind to the props), and A* that
knows every box (``--agent astar``). Conditions:

- hard tasks with 3 props on the route that the route does not know;
- the paper's test phase: hard tasks with 8 random obstacles;
- open-world trips, goals 100-350 m away, time limit in proportion to the path;
- 5 cities made by ``npc-sdk scene generate`` with seeds never trained on, hard tasks with 3 props.

Resumable: an evaluation whose ``eval.json`` exists is not run again. Writes the section
``## Guided navigation`` of the report (``npc-sdk reproduce`` keeps it). The shipped table's
evaluations are kept in ``bench/results/guided-eval/`` (each ``eval.json``): copied to ``--out`` they
rebuild the table without a run; with the ``*-policy`` ones left out, a new policy is measured against
the same A* columns (the A* trips take the longest).

    .venv/bin/python bench/guided_results.py RUN_OR_CHECKPOINT [--episodes 200] [--jobs 2] \\
        [--out runs/guided-eval] [--report docs/results.md]
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

CITY_SEEDS = (101, 102, 103, 104, 105)
"""Generated cities for the generalisation rows (the bundled city is seed 7, the only one trained on)."""
SUITE = ("office", "market", "keep", "parking", "village")
"""The hand-authored levels of bench/levels (never trained on)."""
HELD_OUT_SEED = 101
"""Seed of the generated levels the new rows play: training families use seeds below 100."""
TARGETS = {
    "props": 0.90, "paper": 0.95, "trips": 0.85, "city": 0.85,
    "suite": 0.85, "upper": 0.90, "jumpstairs": 0.90, "blocked": 0.85, "recast": None,
}  # fmt: skip
"""Each row's target (the real-levels issues'): the suite's is per level (pooled: SUITE_POOLED), the
recast rows' is to be within RECAST_GAP of the same episodes on the SDK's routes."""
SUITE_POOLED = 0.90
RECAST_GAP = 0.03
AGENTS = (("policy", "guided"), ("astar-stale", "A*, same stale route"), ("astar", "A*, props known"))
PROPS = ["--difficulty", "hard", "--props", "3", "--obstacles", "0"]


def conditions(out: Path) -> list[dict]:
    rows = [
        {"key": "props", "label": "hard tasks, 3 unknown props on the route", "args": PROPS},
        {"key": "paper", "label": "the paper's test phase (hard, 8 random obstacles)", "args": ["--difficulty", "hard", "--props", "0", "--obstacles", "8"]},
        {"key": "trips", "label": "open-world trips, goals 100-350 m away, 3 props", "args": ["--difficulty", "trip", "--props", "3", "--obstacles", "0"]},
    ]  # fmt: skip
    for seed in CITY_SEEDS:
        scene = out / "cities" / f"city-seed{seed}.json"
        rows.append(
            {
                "key": "city",
                "label": f"generated city, seed {seed} (never trained on), hard, 3 props",
                "args": [*PROPS, "--scene", str(scene)],
                "scene_seed": seed,
                "scene": scene,
            }
        )
    for level in SUITE:
        rows.append(
            {
                "key": "suite",
                "label": f"hand-authored {level}: hard, 3 props in choke points and clusters",
                "args": [*PROPS, "--prop-layout", "choke_cluster", "--scene", f"bench/levels/{level}.json"],
                "level": level,
            }
        )
    rows += [
        {"key": "upper", "label": "starts on upper floors and roofs, goals below or across (15-45 m)", "args": ["--difficulty", "upper", "--props", "0", "--obstacles", "0"]},
        {"key": "jumpstairs", "label": f"jump stairs of 0.3 m risers (jumpstairs:{HELD_OUT_SEED}), hard", "args": ["--difficulty", "hard", "--props", "0", "--obstacles", "0", "--scene", f"jumpstairs:{HELD_OUT_SEED}"]},
        {"key": "blocked", "label": f"blocked routes: a prop cluster shuts the route's way, another exists (rooms:{HELD_OUT_SEED})", "args": [*PROPS, "--prop-layout", "block", "--scene", f"rooms:{HELD_OUT_SEED}"]},
    ]  # fmt: skip
    sdk = [i for i, r in enumerate(rows) if r["key"] in ("props", "suite")]
    for i in sdk:
        base = rows[i]
        where = "the city" if base["key"] == "props" else base["level"]
        rows.append(
            {
                "key": "recast",
                "label": f"Recast/Detour routes, {where}: the episodes of its SDK-route row",
                "args": [*base["args"], "--route-source", "recast"],
                "same_as": i,
            }
        )
    return rows


def _npc_sdk() -> str:
    exe = Path(sys.executable).parent / "npc-sdk"
    return str(exe) if exe.exists() else (shutil.which("npc-sdk") or "npc-sdk")


def command(source: str, agent: str, row: dict, episodes: int, out_dir: Path) -> list[str]:
    head = ["npc-sdk", "eval", source] if agent == "policy" else ["npc-sdk", "eval", "--agent", agent]
    return [*head, "--episodes", str(episodes), "--seed", "0", *row["args"], "--out", str(out_dir)]


def run_one(cmd: list[str], out_dir: Path) -> Path:
    result = out_dir / "eval.json"
    if result.exists():
        return result
    run = subprocess.run([_npc_sdk(), *cmd[1:], "--no-progress"], capture_output=True, text=True)
    if run.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed ({run.returncode}):\n{run.stderr[-2000:]}")
    print(run.stdout.strip().splitlines()[0], flush=True)
    return result


def _cell(r: dict) -> str:
    lo, hi = r["success_ci95"]
    return f"{r['success_rate']:.2f} [{lo:.2f}, {hi:.2f}], SPL {r['spl']:.2f} ({r['episodes']} ep.)"


def _row_results(results: dict, i: int) -> list[dict | None]:
    """Row ``i``'s evaluations, one per agent in AGENTS' order (None where not run)."""
    return [results.get((i, a)) for a, _ in AGENTS]


def _shown(cells: list[dict | None]) -> str:
    return " | ".join(_cell(c) if c is not None else "—" for c in cells)


def _out_dir(out: Path, i: int, row: dict, agent: str) -> Path:
    return out / f"{i:02d}-{row['key']}-{agent}"


def saved_results(out: Path, rows: list[dict]) -> dict:
    """The evaluations already in ``out``: ``(row index, agent)`` -> its ``eval.json`` (a row that
    repeats another's episodes with other routes takes that row's A* columns)."""
    results = {}
    for i, row in enumerate(rows):
        for agent, _ in AGENTS:
            j = row["same_as"] if agent != "policy" and "same_as" in row else i
            path = _out_dir(out, j, rows[j], agent) / "eval.json"
            if path.exists():
                results[(i, agent)] = json.loads(path.read_text(encoding="utf-8"))
    return results


def write_section(
    report: Path,
    rows: list[dict],
    results: dict,
    commands: dict,
    source: str,
    run: str | None = None,
    trip_episodes: int = 50,
    beside: tuple[str, dict, str] | None = None,
) -> None:
    lines = [
        "## Guided navigation",
        "",
        "The product's default: the route-guided policy (`guided` preset, `npc_sdk/policies/guided.onnx`) "
        "follows a route planned on the scene as baked (level 0), and walks around what the route does not "
        "know. Written by `bench/guided_results.py` from `npc-sdk eval` runs; every column of a row plays the "
        "same episodes (test seeds, disjoint from training). Success with its 95 % Wilson interval, then SPL. "
        "The guided policy's env answers `off_route` and `blocked` as a host does, with a new route from where "
        "the NPC stands, still blind to the props, around the places it was blocked at (`route_replan`, "
        "`spec/route.md`). The hand-authored levels (`bench/levels`) and the generated levels of seed "
        f"{HELD_OUT_SEED} were never trained on; the Recast rows play their SDK row's episodes (tasks and "
        "props) on routes from a Recast/Detour NavMesh (`--route-source recast`). "
        "*A\\*, same stale route* plans on the scene as baked, as the route does, and replans when stuck; "
        "*A\\*, props known* plans around every box.",
        "",
        (
            f"Policy: `{source}`, trained by the run `{run}`"
            if run
            else f"Policy: `{source}`"
            if source.endswith(".onnx")
            else f"Policy: the run `{source}`, exported as `npc_sdk/policies/guided.onnx`"
        )
        + f" (its README has the training command). The A* columns of the trips row ran {trip_episodes} "
        "episodes (its stale follower replans over a 350 m window whenever a prop stops it).",
        "",
        "| condition | target | guided | A*, same stale route | A*, props known | met |",
        "|---|---|---|---|---|---|",
    ]
    for i, row in enumerate(rows):
        cells = _row_results(results, i)
        met, goal = _verdict(rows, results, i)
        lines.append(f"| {row['label']} | {goal} | {_shown(cells)} | {met} |")
        if row["key"] == "suite" and row["level"] == SUITE[-1]:
            lines.append(_pooled_line(rows, results))
    lines += ["", *_failure_table(rows, results)]
    if beside is not None:
        lines += ["", *_beside_table(rows, results, *beside)]
    lines += ["", "Commands (each row's three columns; a Recast row's A* columns are its SDK row's):", ""]
    for i, row in enumerate(rows):
        lines.append(f"- {row['label']}:")
        for a, name in AGENTS:
            if (i, a) in commands:
                lines.append(f"  - {name}: `{' '.join(commands[(i, a)])}`")
    lines.append("")
    from npc_sdk.io import atomic_write_text

    text = report.read_text(encoding="utf-8") if report.exists() else ""
    head = text[: text.index("## Guided navigation")] if "## Guided navigation" in text else text
    atomic_write_text(report, head.rstrip("\n") + "\n\n" + "\n".join(lines))


def _verdict(rows: list[dict], results: dict, i: int) -> tuple[str, str]:
    """Row ``i``'s "met" cell and its target's text."""
    row = rows[i]
    guided = results.get((i, "policy"))
    key = row["key"]
    if key == "recast":
        base = results.get((row["same_as"], "policy"))
        goal = f"within {RECAST_GAP:.0%} of the SDK's routes"
        if guided is None or base is None:
            return "not run", goal
        ok = guided["success_rate"] >= base["success_rate"] - RECAST_GAP - 1e-9
        return ("yes" if ok else "**no**"), goal
    target = TARGETS[key]
    goal = f"≥ {target:.0%}" + (" (lower bound ≥ 85 %, SPL ≥ 0.75)" if key == "props" else "")
    if key == "suite":
        goal += " each"
    if guided is None:
        return "not run", goal
    ok = guided["success_rate"] >= target
    if key == "props":
        ok = ok and guided["success_ci95"][0] >= 0.85 and guided["spl"] >= 0.75
    return ("yes" if ok else "**no**"), goal


def _pooled(rows: list[dict], results: dict, agent: str) -> tuple[int, int] | None:
    """(successes, episodes) of ``agent`` over the hand-authored suite's rows, or None if not all ran."""
    got = [results.get((i, agent)) for i, r in enumerate(rows) if r["key"] == "suite"]
    if not got or any(g is None for g in got):
        return None
    return sum(sum(g["successes"]) for g in got), sum(g["episodes"] for g in got)


def _pooled_line(rows: list[dict], results: dict) -> str:
    from npc_sdk.train.evaluate import wilson_interval

    cells, guided = [], None
    for agent, _ in AGENTS:
        pooled = _pooled(rows, results, agent)
        if pooled is None:
            cells.append("—")
            continue
        k, n = pooled
        lo, hi = wilson_interval(k, n)
        cells.append(f"{k / n:.2f} [{lo:.2f}, {hi:.2f}] ({n} ep.)")
        guided = k / n if agent == "policy" else guided
    met = "not run" if guided is None else ("yes" if guided >= SUITE_POOLED else "**no**")
    return f"| hand-authored suite, pooled | ≥ {SUITE_POOLED:.0%} | {' | '.join(cells)} | {met} |"


BESIDE_POINTS = 0.02
"""A second policy shown beside the guided one holds a row when it is within this of the guided
policy's success, or inside its 95 % interval (the compact policy's target, issue "Cheap NPCs")."""


def _beside_table(rows: list[dict], results: dict, source: str, other: dict, folder: str) -> list[str]:
    """The guided policy's success beside a second policy's (``other``: its evaluations of the same
    rows, ``(row index, "policy")`` -> ``eval.json``), row by row, with the difference."""
    lines = [
        f"The compact policy `{source}` (distilled from the guided one, `npc-sdk distill`) on the same "
        f"episodes: it holds a row when within {BESIDE_POINTS * 100:.0f} points of the guided policy or "
        f"inside its 95 % interval. Each row's command is the guided column's with `{source}` in place of "
        f"the policy; its evaluations are kept in `{folder}`.",
        "",
        f"| condition | guided | `{Path(source).name}` | difference | held |",
        "|---|---|---|---|---|",
    ]
    for i, row in enumerate(rows):
        a, b = results.get((i, "policy")), other.get((i, "policy"))
        if a is None:
            continue
        if b is None:
            lines.append(f"| {row['label']} | {_cell(a)} | — | — | not run |")
            continue
        d = b["success_rate"] - a["success_rate"]
        lo, hi = a["success_ci95"]
        held = d >= -BESIDE_POINTS - 1e-9 or lo - 1e-9 <= b["success_rate"] <= hi + 1e-9
        lines.append(
            f"| {row['label']} | {_cell(a)} | {_cell(b)} | {d * 100:+.1f} | {'yes' if held else '**no**'} |"
        )
    return lines


def _speed(r: dict) -> float | None:
    """Mean walking speed (m/s) of an evaluation's successes: path walked over decisions x 0.1 s."""
    speeds = [
        p / (n * 0.1)
        for s, p, n in zip(r["successes"], r["path_lengths"], r["lengths"], strict=True)
        if s and n
    ]
    return sum(speeds) / len(speeds) if speeds else None


def _failure_table(rows: list[dict], results: dict) -> list[str]:
    """How the guided policy's misses failed, and its walking speed beside A*'s, row by row."""
    lines = [
        "How the guided policy's misses ended (`npc-sdk eval`'s failure classes, `FAILURE_CLASSES` of "
        "`npc_sdk/train/evaluate.py`), blocked-route replans per episode, and the walking speed in "
        "successes (path walked over their time; A* that knows the props on the same tasks beside):",
        "",
        "| condition | misses | how they ended | replans (for a block) per episode | speed guided / A* (m/s) |",
        "|---|---|---|---|---|",
    ]
    for i, row in enumerate(rows):
        guided, astar = results.get((i, "policy")), results.get((i, "astar"))
        if guided is None:
            continue
        classes = guided.get("failure_classes") or []
        counts: dict[str, int] = {}
        for c in classes:
            if c:
                counts[c] = counts.get(c, 0) + 1
        how = ", ".join(f"{n} {c}" for c, n in sorted(counts.items(), key=lambda kv: -kv[1])) or "—"
        misses = guided["episodes"] - sum(guided["successes"])
        replans = sum(guided.get("replans") or [0]) / guided["episodes"]
        blocked = sum(guided.get("blocked_replans") or [0]) / guided["episodes"]
        a, b = _speed(guided), _speed(astar) if astar else None
        speed = f"{a:.2f} / {b:.2f}" if a is not None and b is not None else "—"
        lines.append(f"| {row['label']} | {misses} | {how} | {replans:.2f} ({blocked:.2f}) | {speed} |")
    return lines


def _a3c_end(summary: dict, curriculum: dict) -> str:
    """How the A3C phase ended: the hard stage's threshold, the episode budget or ``--max-minutes``."""
    rate, threshold = summary.get("success_rate", 0), curriculum["hard_threshold"]
    done = summary.get("stage") == "done"
    if done and rate >= threshold:
        return f"until the hard stage's moving average reached {threshold:.0%}"
    why = (
        f"the episode budget (`curriculum.max_episodes` {curriculum['max_episodes']})"
        if done
        else "`--max-minutes`"
    )
    return f"stopped by {why} at a hard-stage moving average of {rate:.0%} (the {threshold:.0%} stop was not reached)"


def write_policy_readme(
    path: Path, rows: list[dict], results: dict, source: str, command_line: str, run: str | None = None
) -> None:
    """``npc_sdk/policies/README.md``: what the shipped policy is, how it was trained (from ``run``'s
    config and summary; default: the run ``source`` is or lies in), its test figures."""
    run = Path(run or source)
    run = run if run.is_dir() else run.parent.parent
    if not (run / "config.json").exists():  # the training run is not on this disk: its section stays
        _update_policy_figures(path, rows, results)
        return
    summary = json.loads((run / "summary.json").read_text()) if (run / "summary.json").exists() else {}
    config = json.loads((run / "config.json").read_text())
    pre = summary.get("pretrain") or {}
    scenes = [config["env"]["scene"], *config["env"].get("scenes", [])]
    where = (
        "the bundled city (seed 7)"
        if scenes == ["city"]
        else "a family of cities: " + ", ".join(f"`{s}`" for s in scenes) + " (`city` is `city:7`)"
    )
    lines = [
        "# Shipped policies",
        "",
        "`guided.onnx` is the route-guided policy of the `guided` preset (contract 1.2: the route fields "
        "follow the paper's linear sensor, and past 40 m of route its goal fields look 40 m on along the "
        "route, `spec/observation.md`), `guided.int8.onnx` its int8 variant (same "
        "metadata, 4x smaller), and `guided.npc.json` / `guided.int8.npc.json` the contract as JSON. "
        "`NpcGroup.from_default_policy()` and `npc-sdk play` use `guided.onnx`, sampling its commands.",
        "",
        "## How it was trained",
        "",
        "    " + command_line.replace("\n", "\n    "),
        "",
        f"from scratch on {where}, on 2 cores. `guided-train.json` beside this page is the "
        "run's whole config (its `config.json` less the preset's name), so the command rebuilds it even after "
        "the `guided` preset of `npc_sdk/train/config.py` moves on:",
        "",
        f"- imitation: {config['pretrain']['hard_episodes']} hard and {config['pretrain']['easy_episodes']} easy "
        f"episodes of A* that knows the props, {config['pretrain']['dagger_rounds']} DAgger rounds of "
        f"{config['pretrain']['dagger_episodes']} episodes (A* plays {config['pretrain']['dagger_beta']:.0%} of "
        f"the commands), {pre.get('samples', '?')} labelled states, {pre.get('seconds', 0) / 60:.0f} min;",
        f"- then A3C on the curriculum (lr {config['a3c']['lr']:g}, the labelled states replayed in every "
        f"update, {config['env']['route_props']} props on every route and "
        f"{config['env']['random_obstacles']} random boxes beside it, "
        f"{config['curriculum'].get('hard_jump_share', 0):.0%} of the hard tasks up jumping stairs or a "
        f"ledge): {summary.get('episodes', '?')} episodes, "
        + _a3c_end(summary, config["curriculum"])
        + f"; {summary.get('seconds', 0) / 60:.0f} min in all, imitation included.",
        "",
        "Exported with `npc-sdk export RUN -o npc_sdk/policies/guided.onnx` and `npc-sdk export RUN -o npc_sdk/policies/guided.int8.onnx --int8` (onnx.checker and torch "
        "parity checked).",
        "",
        *_figures_lines(rows, results),
    ]
    from npc_sdk.io import atomic_write_text

    # Sections written by hand after the generated ones ("## Sampling, not greedy", ...) stay.
    kept = ""
    if path.exists():
        old = path.read_text(encoding="utf-8")
        heads = [m.start() for m in re.finditer(r"^## ", old, re.M)]
        own = ("## How it was trained", "## Test figures")
        hand = [h for h in heads if not old.startswith(own, h)]
        kept = old[hand[0] :] if hand else ""
    atomic_write_text(path, "\n".join(lines) + ("\n" + kept if kept else ""))


def _figures_lines(rows: list[dict], results: dict) -> list[str]:
    lines = [
        "## Test figures",
        "",
        'From `npc-sdk eval` of the policy (sampling, test seeds; `docs/results.md`, "Guided '
        'navigation", has every command):',
        "",
        "| condition | guided | A*, same stale route | A*, props known |",
        "|---|---|---|---|",
    ]
    lines += [f"| {row['label']} | {_shown(_row_results(results, i))} |" for i, row in enumerate(rows)]
    return [*lines, ""]


def _update_policy_figures(path: Path, rows: list[dict], results: dict) -> None:
    """Replace the policy README's "## Test figures" section, keeping every other section as it is."""
    from npc_sdk.io import atomic_write_text

    old = path.read_text(encoding="utf-8")
    start = old.index("## Test figures")
    nxt = re.search(r"^## ", old[start + 3 :], re.M)
    end = start + 3 + nxt.start() if nxt else len(old)
    atomic_write_text(path, old[:start] + "\n".join(_figures_lines(rows, results)) + "\n" + old[end:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("source", help="the guided policy: a run directory, a checkpoint or an exported .onnx")
    ap.add_argument("--episodes", type=int, default=200, help="test episodes per evaluation (default 200)")
    ap.add_argument("--trip-baseline-episodes", type=int, default=100, help="A*'s episodes on trips (slow)")
    ap.add_argument("--jobs", type=int, default=2, help="evaluations at once (default 2)")
    ap.add_argument("--out", default="runs/guided-eval", help="where the evaluations go")
    ap.add_argument("--report", default="docs/results.md")
    ap.add_argument("--only", help="comma-separated condition keys to run (props, paper, trips, city)")
    ap.add_argument("--agents", help="comma-separated agents to run (policy, astar-stale, astar)")
    ap.add_argument("--policy-readme", help="also write the shipped policy's README.md here")
    ap.add_argument(
        "--trained-with", default="", help="the command that trained the policy (for --policy-readme)"
    )
    ap.add_argument(
        "--run", help="the run directory that trained the policy (for --policy-readme; default: SOURCE's)"
    )
    ap.add_argument(
        "--beside",
        help="SOURCE=DIR: a second policy's evaluations of the same rows (its `*-policy` folders in DIR, "
        "made by this script with --out DIR), tabled beside the guided policy's",
    )
    args = ap.parse_args()
    out = Path(args.out)
    rows = conditions(out)
    for row in rows:
        if "scene" in row and not row["scene"].exists():
            row["scene"].parent.mkdir(parents=True, exist_ok=True)
            subprocess.run(
                [_npc_sdk(), "scene", "generate", "--size", "400", "--height", "35", "--seed", str(row["scene_seed"]), "-o", str(row["scene"])],
                check=True, capture_output=True,
            )  # fmt: skip
    only = set(args.only.split(",")) if args.only else None
    agents = set(args.agents.split(",")) if args.agents else None
    jobs, commands = {}, {}
    for i, row in enumerate(rows):
        for agent, _ in AGENTS:
            episodes = (
                args.trip_baseline_episodes if row["key"] == "trips" and agent != "policy" else args.episodes
            )
            if agent != "policy" and "same_as" in row:  # A* plans its own path: the row it repeats
                continue
            d = _out_dir(out, i, row, agent)
            asked = (only is None or row["key"] in only) and (agents is None or agent in agents)
            if (d / "eval.json").exists():  # kept (run_one): its command is the one that ran
                episodes = json.loads((d / "eval.json").read_text(encoding="utf-8"))["episodes"]
            commands[(i, agent)] = command(args.source, agent, row, episodes, d)
            if asked:
                jobs[(i, agent)] = (commands[(i, agent)], d)
    with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
        for f in concurrent.futures.as_completed([pool.submit(run_one, cmd, d) for cmd, d in jobs.values()]):
            f.result()  # a failed evaluation stops the table here
    results = saved_results(out, rows)  # these and the earlier runs of those not asked for this time
    trips = next(i for i, r in enumerate(rows) if r["key"] == "trips")
    trip_episodes = results.get((trips, "astar"), {}).get("episodes", args.trip_baseline_episodes)
    beside = None
    if args.beside:
        if "=" not in args.beside:
            raise SystemExit(f"--beside {args.beside}: expected SOURCE=DIR")
        name, folder = args.beside.split("=", 1)
        beside = (name, saved_results(Path(folder), rows), folder)
    write_section(Path(args.report), rows, results, commands, args.source, args.run, trip_episodes, beside)
    print(f"wrote {args.report}")
    if args.policy_readme:
        write_policy_readme(Path(args.policy_readme), rows, results, args.source, args.trained_with, args.run)
        print(f"wrote {args.policy_readme}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
