"""``npc-sdk train``, ``eval``, ``reproduce`` and ``plot``: training policies and measuring them."""

from __future__ import annotations

import argparse
import sys

from npc_sdk.cli import options as opt
from npc_sdk.errors import NpcSdkError
from npc_sdk.task_params import DIFFICULTIES, ROUTE_SOURCES
from npc_sdk.train.config import EVAL_AGENTS as AGENTS
from npc_sdk.train.config import PRESETS, TABLE_I_PRESETS, TRAIN_BACKENDS, CurriculumConfig, bound

PAPER_EPISODES = CurriculumConfig().max_episodes
"""The paper's episode budget per run (the curriculum's default ``max_episodes``)."""


def add_train(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    t = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Train a policy (paper section III-F): easy goals within 4.5 m until 50 % moving-average "
        "success, then hard goals until 90 % or the episode budget. Presets follow Table I: base (FF, with "
        "animation status), var1 (FF, without), var2 (LSTM, 1 layer), var3 (LSTM, 2 layers). The run "
        "directory gets config.json, metrics.csv, checkpoints/latest.pt and summary.json. Ctrl-C stops "
        "cleanly and saves; --resume continues from the latest checkpoint. A 'pretrain' section in "
        "--config first fits the network to the A* baseline's commands (behaviour cloning, DAgger), "
        "see README.",
        parents=[
            opt.scene("default: the preset's, the city"),
            opt.workers("rollout workers: processes or Ray actors (default: one per core)"),
            opt.seed("run seed (default 0)"),
            opt.max_minutes(
                "stop and checkpoint after this many minutes of this call, the pretraining included (exit 0; "
                "--resume continues)"
            ),
            opt.no_progress(),
        ],
    )
    t.add_argument(
        "--preset",
        default=None,
        choices=tuple(PRESETS),
        help="guided (the product's: route-guided, trained with props on the route) or a Table I preset "
        "(default: base, or with --init the preset the policy was trained with)",
    )
    t.add_argument(
        "--init",
        metavar="POLICY_OR_RUN",
        help="fine-tune: start from this policy's weights (an exported .onnx, e.g. "
        "npc_sdk/policies/guided.onnx, a checkpoint or a run directory) instead of from scratch; the "
        "pretraining is skipped (unless the config's pretrain.after_init is true: then it runs on top of "
        "these weights) and the curriculum starts at its hard stage. With --scene, the run "
        "trains on that scene alone (a user's level): npc-sdk train --init POLICY --scene my_level.json "
        "--max-minutes 20",
    )
    t.add_argument(
        "--config", help="YAML, TOML or JSON file overriding preset fields (strict: unknown keys fail)"
    )
    t.add_argument(
        "--backend",
        choices=TRAIN_BACKENDS,
        default="local",
        help="local: worker processes on this machine (default); ray: Ray actors and a learner in this "
        "process (pip install 'npc-sdk[ray]'; docs/training-at-scale.md)",
    )
    t.add_argument(
        "--address",
        help="with --backend ray: the cluster to join, auto or HOST:PORT of its head (default: start a "
        "local Ray with a CPU per worker)",
    )
    t.add_argument(
        "--episodes",
        type=opt.bounded_int(1, int(bound("curriculum.max_episodes"))),
        help="episode budget (default: the preset's)",
    )
    t.add_argument("--out", default="runs/base", help="run directory (default: runs/base)")
    t.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its latest checkpoint"
    )
    t.set_defaults(func=_train)
    return t


def add_eval(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    e = sub.add_parser(
        name,
        **opt.listed(summary),
        description="The test phase of section V: the policy is frozen, obstacles are placed at random, "
        "seeds are disjoint from training. Reports the success rate with its 95 % Wilson interval, the "
        "mean episode length, the path walked and SPL (the walkable graph's shortest paths), and writes "
        "eval.json and a Fig. 10-style curve (test_success.png) to --out (default: "
        "RUN/eval-DIFFICULTY-seedS, runs/POLICY/... for POLICY.onnx, or runs/astar/... for --agent "
        "astar). --agent astar plays the same "
        "episodes with the classic baseline: A* on the layered walkable graph (jump links for high steps "
        "and gaps) and a path follower sending the same six commands through the same controller.",
        parents=[
            opt.scene("default: the run's; the city for astar"),
            opt.seed("test seed (default 0)", default=0),
            opt.props(
                "props placed on each episode's route, unknown to the route (default: 3 for a route-guided "
                "policy, else 0)"
            ),
            opt.prop_layout(default_help=" (default: the run's, route)"),
            opt.no_progress(),
        ],
    )
    e.add_argument(
        "source",
        metavar="RUN_OR_CHECKPOINT",
        nargs="?",
        help="a run directory, a checkpoint file, or an exported policy (.onnx, played through "
        "onnxruntime in its preset's env, e.g. npc_sdk/policies/guided.onnx); not with --agent astar",
    )
    e.add_argument(
        "--agent",
        choices=AGENTS,
        default="policy",
        help="who plays: the policy (default), astar (A* that knows every obstacle and prop) or "
        "astar-stale (the same follower on the route as baked, blind to the props)",
    )
    e.add_argument(
        "--episodes", type=opt.bounded_int(1, 10**5), default=100, help="test episodes (default 100)"
    )
    e.add_argument(
        "--difficulty",
        choices=DIFFICULTIES,
        default="hard",
        help="task difficulty (default hard); trip: an open-world trip, a goal 100-350 m away, with a time "
        "limit in proportion to its path; upper: a start on an upper floor or a roof, a goal 15-45 m "
        "of walking away, mostly below it",
    )
    e.add_argument(
        "--max-decisions",
        type=opt.bounded_int(1, 10**6),
        help="decision cap per episode (default: the run's, 500; 20000 for trips: their time limit decides)",
    )
    e.add_argument(
        "--obstacles",
        type=opt.bounded_int(0, int(bound("env.random_obstacles"))),
        default=8,
        help="random obstacles per episode (default 8)",
    )
    e.add_argument(
        "--route-source",
        choices=ROUTE_SOURCES,
        default=None,
        help="where the routes come from (default: the run's, sdk): sdk, the walk graph's routes; recast, a "
        "NavMesh baked by Recast/Detour at the character's radius with off-mesh links on jump risers and "
        "ledges (the same tasks and props as sdk; needs librecast-dev); mixed, either per episode",
    )
    e.add_argument(
        "--replan",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="on off_route or blocked, plan a new route from where the NPC stands (around the places "
        "it was blocked at), as a host does (default: the run's env.route_replan, on for the guided "
        "preset; needs a route-guided policy)",
    )
    e.add_argument(
        "--goal-horizon",
        type=opt.bounded_float(0, 1000),
        default=None,
        metavar="M",
        help="an ablation: play with this goal horizon (m of route the goal fields look ahead; 0: the "
        "goal however far) instead of the policy's own (route metadata; spec/route.md)",
    )
    e.add_argument("--greedy", action="store_true", help="take the most likely command instead of sampling")
    e.add_argument(
        "--render",
        type=opt.bounded_int(0, 1000),
        default=0,
        metavar="N",
        help="write Fig. 11-style pictures of N episodes",
    )
    e.add_argument("--out", help="output directory")
    e.set_defaults(func=_eval)
    return e


def add_reproduce(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    rp = sub.add_parser(
        name,
        **opt.listed(summary),
        description="For each seed, then each configuration of Table I: train on the default scene to the "
        "curriculum's end (resuming from the run's checkpoint; finished runs are skipped), then run the test "
        "phase on hard tasks with random obstacles. The A* baseline plays the same test episodes. Writes "
        "--report (docs/results.md) with a table (test success with 95 % CI, SPL, episodes to 50 % and "
        "90 %, wall-clock), Fig. 9-11-style figures in a folder beside it, and the paper's claims set "
        f"against the measurements. A full reproduction ({len(TABLE_I_PRESETS)} x {PAPER_EPISODES:,} "
        "episodes per seed) takes hours on 2 cores: bound each invocation with --max-minutes and run the "
        "same command again to continue.",
        parents=[
            opt.scene("default: the city"),
            opt.workers("worker processes per run (default: one per core)"),
            opt.max_minutes("stop (resumably) after this many minutes"),
            opt.no_progress("no progress bars"),
        ],
    )
    rp.add_argument(
        "--episodes",
        type=opt.bounded_int(1, 10**7),
        default=PAPER_EPISODES,
        help=f"episode budget per run (default {PAPER_EPISODES}, the presets' curriculum.max_episodes)",
    )
    rp.add_argument(
        "--seeds", type=opt.bounded_int(1, 100), default=3, help="seeds per configuration (default 3)"
    )
    rp.add_argument("--out", default="runs/repro", help="directory of the runs (default runs/repro)")
    rp.add_argument(
        "--presets",
        default=",".join(TABLE_I_PRESETS),
        help="comma-separated configurations to run (default all of Table I)",
    )
    rp.add_argument("--config", help="YAML, TOML or JSON file overriding every preset alike")
    rp.add_argument(
        "--test-episodes",
        type=opt.bounded_int(1, 10**5),
        default=100,
        help="test episodes per run (default 100)",
    )
    rp.add_argument("--report", default="docs/results.md", help="results page to write")
    rp.set_defaults(func=_reproduce)
    return rp


def add_distill(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    from npc_sdk.train.config import MODEL_ENCODERS, DistillConfig

    d = DistillConfig()
    ds = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Train a smaller student on an exported policy's own action distributions, in the "
        "teacher's training distribution (its preset's env and curriculum, jump stairs included; its "
        "observation and route parameters). Round 0: the teacher "
        "plays; then the student plays and the teacher's command replaces its own with a probability "
        "that halves each round (DAgger: the student learns to recover from its own mistakes). The "
        "teacher labels every state with its probabilities and value; after each round the student is "
        "fitted to every state so far (KL to the teacher's distribution, plus the value). Each round "
        "ends in a checkpoint: `npc-sdk export RUN` writes the student with the teacher's contract; "
        "`--resume` continues a run that --max-minutes stopped.",
        formatter_class=opt.DefaultsHelp,
        parents=[opt.no_progress("no progress bar")],
    )
    ds.add_argument("teacher", nargs="?", help="the exported policy to distil (.onnx); not with --resume")
    ds.add_argument("--out", required=True, help="the run directory to write")
    ds.add_argument(
        "--encoder", choices=list(MODEL_ENCODERS), default=d.encoder, help="the student's visual encoder"
    )
    ds.add_argument(
        "--hidden", type=opt.bounded_int(1, 4096), default=d.hidden, help="the student's dense width"
    )
    ds.add_argument(
        "--rounds", type=opt.bounded_int(1, 1000), default=d.rounds, help="rounds of play, label, fit"
    )
    ds.add_argument(
        "--episodes", type=opt.bounded_int(1, 10**6), default=d.episodes, help="episodes per round"
    )
    ds.add_argument(
        "--epochs", type=opt.bounded_int(0, 1000), default=d.epochs, help="passes over the states per round"
    )
    ds.add_argument(
        "--seed", type=opt.bounded_int(0, 2**31 - 1), default=d.seed, help="seed of the episodes and fits"
    )
    ds.add_argument(
        "--max-minutes",
        type=opt.bounded_float(0, 10**6, lo_open=True),
        default=d.max_minutes,
        help="stop after the round that passes this",
    )
    ds.add_argument("--resume", action="store_true", help="continue the distillation in --out")
    ds.set_defaults(func=_distill)
    return ds


def _distill(args: argparse.Namespace) -> int:
    from npc_sdk.train.config import DistillConfig
    from npc_sdk.train.distill import distill

    if not args.resume and not args.teacher:
        print("npc-sdk distill: give the TEACHER.onnx to distil (or --resume a run)", file=sys.stderr)
        return 2
    cfg = DistillConfig(
        encoder=args.encoder,
        hidden=args.hidden,
        rounds=args.rounds,
        episodes=args.episodes,
        epochs=args.epochs,
        seed=args.seed,
        max_minutes=args.max_minutes,
    )
    report = distill(
        args.teacher,
        args.out,
        None if args.resume else cfg,
        resume=args.resume,
        progress=not args.no_progress,
    )
    s = report["student"]
    print(f"student: {s['parameters']:,} parameters, {s['flops'] / 1e6:.2f} MFLOP a decision")
    for r in report["rounds"]:
        print(
            f"round {r['round']}: teacher share {r['beta']:.3f}, success {r['success']:.3f}, "
            f"{r['states']:,} states, KL {r['kl']}, agreement {r['agreement']:.3f}"
        )
    print(
        report.get("stopped") or f"wrote {args.out}: export it with npc-sdk export {args.out} -o small.onnx"
    )
    return 0


def add_plot(sub, name: str, summary: str | None) -> argparse.ArgumentParser:
    pl = sub.add_parser(
        name,
        **opt.listed(summary),
        description="Success per episode, moving average of the last --window episodes, for one or several "
        "runs on one figure; dashed lines mark curriculum stage changes. An npc-sdk eval result (its "
        "eval.json or folder) is drawn as its test curve, so a policy and the A* baseline on the same "
        "episodes share a figure.",
    )
    pl.add_argument("runs", nargs="+", metavar="RUN", help="run directories, or eval.json files or folders")
    pl.add_argument("-o", "--output", required=True, help="PNG file to write")
    pl.add_argument(
        "--window", type=opt.bounded_int(1, 10**5), default=100, help="moving-average window (default 100)"
    )
    pl.set_defaults(func=_plot)
    return pl


def _sigterm_interrupts() -> None:
    """SIGTERM (`kill PID`) stops a command as Ctrl-C does, from its first line on: a clean line and
    exit 130, never a bare -15 (the trainer installs its own graceful handlers later)."""
    import signal
    import threading

    def interrupt(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, interrupt)


def _train(args: argparse.Namespace) -> int:
    _sigterm_interrupts()
    from npc_sdk.train.config import load_config
    from npc_sdk.train.trainer import train

    overrides: dict = {}
    preset = args.preset
    if args.init:
        if args.resume:
            print(
                "npc-sdk train: --init starts a run; --resume continues one (leave out --init)",
                file=sys.stderr,
            )
            return 2
        overrides["init"] = args.init
        preset = preset or _init_preset(args.init)
        if args.scene:
            overrides.setdefault("env", {})["scenes"] = []  # fine-tuning on that level alone
    preset = preset or "base"
    if args.scene:
        overrides.setdefault("env", {})["scene"] = args.scene
    if args.workers is not None:
        overrides.setdefault("a3c", {})["workers"] = args.workers
    if args.episodes is not None:
        overrides.setdefault("curriculum", {})["max_episodes"] = args.episodes
    if args.seed is not None:
        overrides["seed"] = args.seed
    config = None
    if not args.resume or args.config or overrides or preset != "base":
        config = load_config(args.config, preset, overrides)
    max_seconds = None if args.max_minutes is None else args.max_minutes * 60
    r = train(
        config,
        args.out,
        resume=args.resume,
        progress=not args.no_progress,
        max_seconds=max_seconds,
        backend=args.backend,
        address=args.address,
    )
    if r.signalled:
        state = "interrupted, resume with --resume"
    elif r.interrupted:
        state = f"stopped after --max-minutes in stage {r.stage}, continue with --resume"
    else:
        state = "the curriculum finished" if r.stage == "done" else f"stage {r.stage}"
    print(
        f"{r.run_dir}: {r.episodes} episodes in {r.seconds / 60:.1f} min, {state}, "
        f"moving-average success {r.success_rate:.2f}"
    )
    # 130 after Ctrl-C or SIGTERM, as shells expect; a --max-minutes stop is what was asked for: 0.
    return 130 if r.signalled and r.stage != "done" else 0


def _init_preset(source: str) -> str:
    """The preset the policy or run at ``source`` was trained with (``base`` if it does not say)."""
    import json
    from pathlib import Path

    p = Path(source)
    if p.suffix == ".onnx":
        import onnx

        try:
            meta = {m.key: m.value for m in onnx.load(str(p), load_external_data=False).metadata_props}
            preset = json.loads(meta.get("training", "{}")).get("preset")
        except Exception as e:  # onnx's own decode errors too: one line naming the file
            raise NpcSdkError(f"{p}: not a readable exported policy ({e})") from None
    else:
        from npc_sdk.train.checkpoint import load_checkpoint

        preset = load_checkpoint(p)["config"].get("preset")
    return preset if preset in PRESETS else "base"


def _eval(args: argparse.Namespace) -> int:
    from npc_sdk.train.evaluate import evaluate

    r = evaluate(
        args.source,
        agent=args.agent,
        scene=args.scene,
        episodes=args.episodes,
        seed=args.seed,
        difficulty=args.difficulty,
        obstacles=args.obstacles,
        props=args.props,
        max_decisions=args.max_decisions,
        replan=args.replan,
        goal_horizon=args.goal_horizon,
        prop_layout=args.prop_layout,
        route_source=args.route_source,
        greedy=args.greedy,
        render=args.render,
        out=args.out,
        progress=not args.no_progress,
    )
    lo, hi = r.success_ci95
    print(
        f"{r.preset} on {r.difficulty} tasks, {r.episodes} test episodes (seed {r.seed}, "
        f"{sum(r.placed_obstacles) / r.episodes:.1f} boxes placed on average, "
        f"{sum(r.placed_props) / r.episodes:.1f} of them props on the route): "
        f"success {r.success_rate:.3f} [95 % CI {lo:.3f}, {hi:.3f}], "
        f"mean length {r.mean_length:.1f} decisions, path walked {r.mean_path_length:.1f} m "
        f"(shortest {r.mean_shortest_path:.1f} m), SPL {r.spl:.3f}"
        + (
            f", {sum(r.replans) / r.episodes:.1f} new routes per episode"
            f" ({sum(r.blocked_replans) / r.episodes:.1f} for a block)"
            if r.replan
            else ""
        )
        + (f", goal horizon {r.goal_horizon:g} m" if r.goal_horizon else "")
    )
    if any(r.failure_classes):
        counts = ", ".join(f"{n} {name}" for name, n in r.failure_counts().items())
        print(f"failures: {counts}")
    print(f"wrote {r.output_dir}/eval.json and test_success.png")
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    from npc_sdk.train.reproduce import reproduce

    reproduce(
        args.out,
        episodes=args.episodes,
        seeds=args.seeds,
        presets=tuple(p.strip() for p in args.presets.split(",") if p.strip()),
        config=args.config,
        scene=args.scene,
        workers=args.workers,
        test_episodes=args.test_episodes,
        max_minutes=args.max_minutes,
        report=args.report,
        progress=not args.no_progress,
    )
    return 0


def _plot(args: argparse.Namespace) -> int:
    from npc_sdk.train.reports import plot_runs

    print(f"wrote {plot_runs(args.runs, args.output, args.window)}")
    return 0
