"""The ``npc-sdk`` command: parses arguments and dispatches to the packages. No logic of its own.

Every expected failure (a bad file, a bad value) is an :class:`~npc_sdk.errors.NpcSdkError`; it is
printed as one line on stderr and the command exits with status 1, never with a traceback.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence

from npc_sdk import __version__
from npc_sdk.errors import NpcSdkError
from npc_sdk.task_params import DIFFICULTIES, PROP_LAYOUTS, ROUTE_SOURCES
from npc_sdk.train.config import EVAL_AGENTS as AGENTS
from npc_sdk.train.config import PRESETS, TABLE_I_PRESETS, TRAIN_BACKENDS, CurriculumConfig, bound

LEVEL_KINDS = ("rooms", "compound", "terraces", "jumpstairs")
"""The level generators ``scene generate --kind`` offers (``sim_reference.levels.LEVEL_KINDS``)."""

_SCENE = (
    "scene file, bundled name (city, playground), city:SEED (a generated city) or KIND:SEED (rooms, "
    "compound, terraces, jumpstairs: a generated level)"
)
_PAPER_EPISODES = CurriculumConfig().max_episodes
"""The paper's episode budget per run (the curriculum's default ``max_episodes``)."""

EPILOG = """\
commands:
  play [POLICY.onnx]        send NPCs across the city with the shipped route-guided policy, no training
  anim validate FILE        check an animation graph document
  anim simulate ...         drive the character controller with a command schedule
  scene generate ...        build a procedural city scene (Fig. 8)
  scene validate FILE       check a scene document
  scene render SCENE ...    top-down picture of a scene, with an episode overlay (Fig. 11) or its floors
  train --preset guided ... train a policy: imitation of A*, A3C and the curriculum (guided, Table I)
  eval RUN_OR_CHECKPOINT    test phase: success with a 95 % interval, SPL, Fig. 10 curve
  plot RUN... -o fig.png    training success curves of runs on one figure (Fig. 9)
  export RUN -o p.onnx      a trained policy as a self-describing ONNX model
  export-fmu -o ctl.fmu     the character controller as an FMI 2.0 co-simulation FMU
  build-capi -o DIR         the runtime as a C shared library, native or --python (spec/c_abi/npc_sdk.h)
  vectors [--check]         write or replay the golden vectors of spec/vectors (recorded host frames)
  reproduce ...             train and test Table I and the A* baseline, write docs/results.md

Run `npc-sdk COMMAND --help` for the options of each. Contracts: spec/ in the source tree.
"""


class _DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where it has none (no "(default: None)")."""

    def _get_help_string(self, action):
        if action.default is None or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def _command_list(text: str) -> list[int]:
    from npc_sdk.runtime.contract import COMMAND_CODES

    out = []
    for item in text.split(","):
        item = item.strip()
        if item in COMMAND_CODES:
            out.append(COMMAND_CODES[item])
            continue
        try:
            out.append(int(item))
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{item!r} is not a command: use codes -1..5 or names {', '.join(COMMAND_CODES)}"
            ) from None
    return out


def _param(text: str) -> tuple[str, float]:
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE, e.g. walk_speed=1.2")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {value!r} is not a number") from None


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="npc-sdk",
        description="npc-sdk: two-level navigation control for animated NPCs "
        "(a neural policy picks commands; a character controller and an animation graph execute them).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"npc-sdk {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    anim = sub.add_parser("anim", help="animation graph tools", description="Animation graph tools.")
    anim_sub = anim.add_subparsers(dest="anim_command", metavar="SUBCOMMAND", required=True)

    v = anim_sub.add_parser(
        "validate",
        help="validate an animation graph document",
        description="Validate an animation graph JSON document (spec/anim_graph.md). "
        "Prints OK, or the error with the JSON path of the bad field and exits 1.",
    )
    v.add_argument("file", help="path to the animation graph JSON document")
    v.set_defaults(func=_anim_validate)

    s = anim_sub.add_parser(
        "simulate",
        help="simulate the controller and animation graph under a command schedule",
        description="Hold each command of a schedule for --hold seconds on flat ground, stepping the "
        "character controller every --dt seconds, and print the timeline of animation state, "
        "height and velocity (or plot it with --plot).",
        formatter_class=_DefaultsHelp,
    )
    s.add_argument(
        "--commands",
        type=_command_list,
        required=True,
        help="comma-separated commands: codes 0 forward, 1 backward, 2 turn_left, 3 turn_right, "
        "4 jump, 5 jump_forward, -1 none; or their names",
    )
    s.add_argument(
        "--hold",
        type=_bounded_float(0, 600, lo_open=True),
        default=0.5,
        help="seconds each command is held, (0, 600]",
    )
    s.add_argument(
        "--dt",
        type=_bounded_float(0, 1, lo_open=True),
        default=0.02,
        help="host frame time in seconds, (0, 1]",
    )
    s.add_argument(
        "--tail", type=_bounded_float(0, 600), default=1.0, help="seconds of no command at the end, [0, 600]"
    )
    s.add_argument("--graph", help="animation graph JSON (default: the shipped humanoid graph)")
    s.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="override a controller parameter (repeatable), e.g. --param jump_height=0.8",
    )
    s.add_argument("--plot", metavar="PNG", help="write a plot of the timeline to this PNG file")
    s.add_argument("--every", type=_bounded_int(1, 10**6), default=1, help="print every Nth frame")
    s.add_argument("--summary", action="store_true", help="print only the state segments and events")
    s.set_defaults(func=_anim_simulate)

    scene = sub.add_parser("scene", help="scene tools", description="Scene tools (needs npc-sdk[train]).")
    scene_sub = scene.add_subparsers(dest="scene_command", metavar="SUBCOMMAND", required=True)
    g = scene_sub.add_parser(
        "generate",
        help="generate a procedural scene: a city, or another kind of level",
        description="Generate a city of streets, open squares, buildings and towers, ramps, stairs (some "
        "needing jumps), walls, low obstacles and walkways over streets, like the paper's Fig. 8; or, "
        "with --kind, another kind of level (72 x 72 m): rooms (buildings with rooms on two floors, "
        "doors, a corridor, inner stairs with a landing, balconies), compound (a walled compound with "
        "gates, a courtyard, a rampart walk, a tower), terraces (terraces and a quay with drops, gaps to "
        "jump), jumpstairs (platforms reached only by 0.3 m jump stairs). KIND:SEED names the same "
        "level wherever a scene is asked for.",
        formatter_class=_DefaultsHelp,
    )
    g.add_argument(
        "--kind",
        choices=("city", *LEVEL_KINDS),
        default="city",
        help="what to generate (--size and --height are the city's)",
    )
    g.add_argument(
        "--size", type=_bounded_float(80, 1000), default=400.0, help="width and depth in metres, [80, 1000]"
    )
    g.add_argument(
        "--height",
        type=_bounded_float(5, 200),
        default=35.0,
        help="scene height in metres (tallest tower), [5, 200]",
    )
    g.add_argument(
        "--seed", type=_bounded_int(0, bound("seed")), default=7, help="random seed (the bundled city uses 7)"
    )
    g.add_argument("-o", "--output", required=True, help="scene JSON file to write")
    g.set_defaults(func=_scene_generate)
    sv = scene_sub.add_parser(
        "validate",
        help="validate a scene document",
        description="Validate a scene JSON document (spec/scene.md); exits 1 on error.",
    )
    sv.add_argument("file", help="scene JSON, or a bundled scene name: city, playground")
    sv.set_defaults(func=_scene_validate)
    r = scene_sub.add_parser(
        "render",
        help="render a scene top-down, optionally with an episode",
        description="Write a top-down PNG of a scene: heights as colours, walls, ramps and stairs outlined. "
        "With --episode, overlay an episode in the style of Fig. 11: red walking, blue jumps, the goal "
        "green; the picture is then cropped around the episode unless --full.",
        formatter_class=_DefaultsHelp,
    )
    r.add_argument("scene", help="scene JSON, or a bundled scene name: city, playground")
    r.add_argument(
        "--episode", help="an episode record JSON, or a built-in agent to play one: greedy, random"
    )
    r.add_argument(
        "--seed", type=_bounded_int(0, bound("seed")), default=0, help="seed of the played episode"
    )
    r.add_argument(
        "--difficulty", choices=("easy", "hard"), default="hard", help="task of the played episode"
    )
    r.add_argument("--save-episode", metavar="JSON", help="also write the played episode's record here")
    r.add_argument("--full", action="store_true", help="show the whole scene even with an episode")
    r.add_argument(
        "--floors",
        action="store_true",
        help="three panels instead: the top surface, the ground floor, and the floors above it (for levels "
        "with floors over floors); not with --episode",
    )
    r.add_argument("-o", "--output", required=True, help="PNG file to write")
    r.set_defaults(func=_scene_render)

    t = sub.add_parser(
        "train",
        help="train a navigation policy with A3C and curriculum learning",
        description="Train a policy (paper section III-F): easy goals within 4.5 m until 50 % moving-average "
        "success, then hard goals until 90 % or the episode budget. Presets follow Table I: base (FF, with "
        "animation status), var1 (FF, without), var2 (LSTM, 1 layer), var3 (LSTM, 2 layers). The run "
        "directory gets config.json, metrics.csv, checkpoints/latest.pt and summary.json. Ctrl-C stops "
        "cleanly and saves; --resume continues from the latest checkpoint. A 'pretrain' section in "
        "--config first fits the network to the A* baseline's commands (behaviour cloning, DAgger), "
        "see README.",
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
        "--scene",
        help=f"{_SCENE} (default: the preset's, the city)",
    )
    t.add_argument(
        "--workers",
        type=_bounded_int(1, bound("workers")),
        help="rollout workers: processes or Ray actors (default: one per core)",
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
        type=_bounded_int(1, bound("max_episodes")),
        help="episode budget (default: the preset's)",
    )
    t.add_argument("--seed", type=_bounded_int(0, bound("seed")), help="run seed (default 0)")
    t.add_argument("--out", default="runs/base", help="run directory (default: runs/base)")
    t.add_argument(
        "--resume", action="store_true", help="continue the run in --out from its latest checkpoint"
    )
    t.add_argument(
        "--max-minutes",
        type=_bounded_float(0, 10**6, lo_open=True),
        help="stop and checkpoint after this many minutes of this call, the pretraining included (exit 0; "
        "--resume continues)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.set_defaults(func=_train)

    e = sub.add_parser(
        "eval",
        help="test phase of a trained policy or of the A* baseline",
        description="The test phase of section V: the policy is frozen, obstacles are placed at random, "
        "seeds are disjoint from training. Reports the success rate with its 95 % Wilson interval, the "
        "mean episode length, the path walked and SPL (the walkable graph's shortest paths), and writes "
        "eval.json and a Fig. 10-style curve (test_success.png) to --out (default: "
        "RUN/eval-DIFFICULTY-seedS, runs/POLICY/... for POLICY.onnx, or runs/astar/... for --agent "
        "astar). --agent astar plays the same "
        "episodes with the classic baseline: A* on the layered walkable graph (jump links for high steps "
        "and gaps) and a path follower sending the same six commands through the same controller.",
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
        "--scene",
        help=f"{_SCENE} (default: the run's; the city for astar)",
    )
    e.add_argument("--episodes", type=_bounded_int(1, 10**5), default=100, help="test episodes (default 100)")
    e.add_argument("--seed", type=_bounded_int(0, bound("seed")), default=0, help="test seed (default 0)")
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
        type=_bounded_int(1, 10**6),
        help="decision cap per episode (default: the run's, 500; 20000 for trips: their time limit decides)",
    )
    e.add_argument(
        "--obstacles",
        type=_bounded_int(0, bound("random_obstacles")),
        default=8,
        help="random obstacles per episode (default 8)",
    )
    e.add_argument(
        "--props",
        type=_bounded_int(0, bound("route_props")),
        help="props placed on each episode's route, unknown to the route (default: 3 for a route-guided "
        "policy, else 0)",
    )
    e.add_argument(
        "--prop-layout",
        choices=PROP_LAYOUTS,
        default=None,
        help="where the props stand (default route: on the route's ground cells, 3 m apart, away from "
        "links); choke: doorways, corridors, stair and ramp feet and tops, any floor; cluster: 2-3 "
        "touching boxes; wall: against walls beside the route; mixed: each prop one of these; "
        "choke_cluster: choke points and clusters (the hand-authored suite's test); block: a cluster that "
        "shuts the route's way where another way exists",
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
        type=_bounded_float(0, 1000),
        default=None,
        metavar="M",
        help="an ablation: play with this goal horizon (m of route the goal fields look ahead; 0: the "
        "goal however far) instead of the policy's own (route metadata; spec/route.md)",
    )
    e.add_argument("--greedy", action="store_true", help="take the most likely command instead of sampling")
    e.add_argument(
        "--render",
        type=_bounded_int(0, 1000),
        default=0,
        metavar="N",
        help="write Fig. 11-style pictures of N episodes",
    )
    e.add_argument("--out", help="output directory")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.set_defaults(func=_eval)

    rp = sub.add_parser(
        "reproduce",
        help=f"train, test and compare Table I (presets {', '.join(TABLE_I_PRESETS)}) and the A* baseline",
        description="For each seed, then each configuration of Table I: train on the default scene to the "
        "curriculum's end (resuming from the run's checkpoint; finished runs are skipped), then run the test "
        "phase on hard tasks with random obstacles. The A* baseline plays the same test episodes. Writes "
        "--report (docs/results.md) with a table (test success with 95 % CI, SPL, episodes to 50 % and "
        "90 %, wall-clock), Fig. 9-11-style figures in a folder beside it, and the paper's claims set "
        f"against the measurements. A full reproduction ({len(TABLE_I_PRESETS)} x {_PAPER_EPISODES:,} "
        "episodes per seed) takes hours on 2 cores: bound each invocation with --max-minutes and run the "
        "same command again to continue.",
    )
    rp.add_argument(
        "--episodes",
        type=_bounded_int(1, 10**7),
        default=_PAPER_EPISODES,
        help=f"episode budget per run (default {_PAPER_EPISODES}, the presets' curriculum.max_episodes)",
    )
    rp.add_argument(
        "--seeds", type=_bounded_int(1, 100), default=3, help="seeds per configuration (default 3)"
    )
    rp.add_argument("--out", default="runs/repro", help="directory of the runs (default runs/repro)")
    rp.add_argument(
        "--presets",
        default=",".join(TABLE_I_PRESETS),
        help="comma-separated configurations to run (default all of Table I)",
    )
    rp.add_argument("--config", help="YAML, TOML or JSON file overriding every preset alike")
    rp.add_argument(
        "--scene",
        help=f"{_SCENE} (default: the city)",
    )
    rp.add_argument(
        "--workers",
        type=_bounded_int(1, bound("workers")),
        help="worker processes per run (default: one per core)",
    )
    rp.add_argument(
        "--test-episodes",
        type=_bounded_int(1, 10**5),
        default=100,
        help="test episodes per run (default 100)",
    )
    rp.add_argument(
        "--max-minutes",
        type=_bounded_float(0, 10**6, lo_open=True),
        help="stop (resumably) after this many minutes",
    )
    rp.add_argument("--report", default="docs/results.md", help="results page to write")
    rp.add_argument("--no-progress", action="store_true", help="no progress bars")
    rp.set_defaults(func=_reproduce)

    pl = sub.add_parser(
        "plot",
        help="plot training success curves (Fig. 9) and test curves (Fig. 10)",
        description="Success per episode, moving average of the last --window episodes, for one or several "
        "runs on one figure; dashed lines mark curriculum stage changes. An npc-sdk eval result (its "
        "eval.json or folder) is drawn as its test curve, so a policy and the A* baseline on the same "
        "episodes share a figure.",
    )
    pl.add_argument("runs", nargs="+", metavar="RUN", help="run directories, or eval.json files or folders")
    pl.add_argument("-o", "--output", required=True, help="PNG file to write")
    pl.add_argument(
        "--window", type=_bounded_int(1, 10**5), default=100, help="moving-average window (default 100)"
    )
    pl.set_defaults(func=_plot)

    pa = sub.add_parser(
        "play",
        help="send NPCs across a city with the shipped route-guided policy (or POLICY.onnx)",
        description="Play a policy through the npc-sdk runtime with the reference sim as the engine: each "
        "NPC gets a task, the route the sim's navigation query plans on the scene as baked (props placed "
        "since are unknown to it), and the runtime drives it every frame; an NPC that leaves its route gets "
        "a new one. Writes one zoomed panel per NPC (its route, walk, jumps, props, goal, whether it "
        "arrived). Without POLICY.onnx it plays the policy that ships in npc_sdk/policies. Needs the train "
        "extra (the reference sim).",
        formatter_class=_DefaultsHelp,
    )
    pa.add_argument("policy", nargs="?", help="an exported policy (default: the shipped route-guided one)")
    pa.add_argument(
        "--scene",
        default="city",
        help=_SCENE,
    )
    pa.add_argument("--npcs", type=_bounded_int(1, 64), default=6, help="NPCs to send")
    pa.add_argument(
        "--seconds",
        type=_bounded_float(0, 3600, lo_open=True),
        default=60.0,
        help="longest play (s), (0, 3600]",
    )
    pa.add_argument("--difficulty", choices=DIFFICULTIES, default="hard", help="their tasks")
    pa.add_argument(
        "--props",
        type=_bounded_int(0, bound("route_props")),
        default=3,
        help="props on each route, up to (fewer where it has no room)",
    )
    pa.add_argument(
        "--prop-layout",
        choices=PROP_LAYOUTS,
        default="route",
        help="where the props stand, as for eval (choke: doorways, corridors, stair and ramp feet; "
        "choke_cluster: choke points and clusters, the hand-authored suite's test; block: a cluster that "
        "shuts the route's way, so the NPC is blocked and the host plans around it)",
    )
    pa.add_argument(
        "--seed", type=_bounded_int(0, bound("seed")), default=0, help="seed of the tasks and sampling"
    )
    pa.add_argument("-o", "--output", default="play.png", help="PNG to write")
    pa.set_defaults(func=_play)

    ex = sub.add_parser(
        "export",
        help="export a trained policy to ONNX",
        description="Export a policy to ONNX (spec/onnx.md): inputs visual and linear (and h_in, c_in for "
        "LSTM policies); outputs logits, probs, value, command and action_vector (and h_out, c_out). "
        "The metadata carries the whole contract. The export is checked with onnx.checker and against "
        "torch at batch 1 and 3 (and 20 recurrent steps). The opset is the lowest the graph converts to "
        "(at most 17), with the IR version that goes with it, so older runtimes load it (onnxruntime "
        "1.17, Unity Sentis at 15); --opset N asks for one. With --int8 the OUTPUT is a statically "
        "quantized model (QDQ, calibrated on observations from the policy's scene): it reports its size, "
        "speed and greedy-command agreement against the float model, which it does not keep.",
    )
    ex.add_argument("source", metavar="RUN_OR_CHECKPOINT", help="a run directory or a checkpoint file")
    ex.add_argument("-o", "--output", required=True, help="the .onnx file to write")
    ex.add_argument("--int8", action="store_true", help="write the int8 model (static, QDQ) to OUTPUT")
    ex.add_argument(
        "--opset",
        type=_bounded_int(7, 18),
        help="the ONNX opset to write, [7, 18] (default: the lowest the graph needs, at most 17)",
    )
    ex.set_defaults(func=_export)

    vc = sub.add_parser(
        "vectors",
        help="write or replay the golden vectors (spec/vectors)",
        description="Golden vectors (spec/vectors/README.md): recorded host frames in language-neutral "
        "JSON for the controller, the observation, route tracking, sampling and a whole group, from "
        "the Python reference runtime. Without --check, writes them into DIR (the group's from the "
        "shipped policy, or --policy); with --check, replays DIR's vectors on this runtime and lists "
        "every mismatch (exit 1 when there is one).",
    )
    vc.add_argument("-o", "--dir", default="spec/vectors", help="the folder (default spec/vectors)")
    vc.add_argument("--policy", help="the .onnx policy the group's vectors record (default: the shipped one)")
    vc.add_argument("--check", action="store_true", help="replay the vectors in DIR instead of writing")
    vc.set_defaults(func=_vectors)

    bc = sub.add_parser(
        "build-capi",
        help="build the C ABI shared library",
        description="Build libnpc_sdk.so with npc_sdk.h and npc_sdk_env.sh into DIR (spec/c_abi.md). By "
        "default the library is the native core (C99, make and a C compiler; no Python in the host): "
        "it runs the model in onnxruntime's C library, which npc_sdk_env.sh points NPC_ONNXRUNTIME at. "
        "With --python it embeds CPython and runs the Python runtime (cffi embedding mode), which also "
        "runs recurrent (LSTM) policies.",
    )
    bc.add_argument("-o", "--output", required=True, metavar="DIR", help="output directory")
    bc.add_argument(
        "--windows",
        action="store_true",
        help="cross-build the native core for Windows x64 with mingw-w64 instead: npc_sdk.dll, its "
        "import library libnpc_sdk.dll.a, the headers and onnxruntime.dll (from onnxruntime's win_amd64 "
        "wheel, fetched with pip); needs Debian's gcc-mingw-w64-x86-64-posix",
    )
    bc.add_argument(
        "--python",
        action="store_true",
        help="embed CPython and the Python runtime instead of the native core (needs cffi)",
    )
    bc.set_defaults(func=_build_capi)

    fm = sub.add_parser(
        "export-fmu",
        help="package the character controller as an FMI 2.0 co-simulation FMU",
        description="Build an FMI 2.0 co-simulation FMU of the level-2 character controller and its "
        "animation graph (pythonfmu). Inputs: command, ground_height; outputs: position, yaw, velocity, "
        "animation status and state; every controller parameter is an FMU parameter (spec/fmu.md). The "
        "FMU runs in the host's Python 3 (standard library only); with --native it is the native C core "
        "(a Linux binary, with --win64 a Windows x64 one too, and its C sources; no Python), with the "
        "same variables.",
    )
    fm.add_argument(
        "--native",
        action="store_true",
        help="build the FMU from the native C core (needs make, a C compiler and fmpy's FMI headers)",
    )
    fm.add_argument(
        "--win64",
        action="store_true",
        help="with --native: also a Windows x64 binary, cross-built with mingw-w64 (Debian's "
        "gcc-mingw-w64-x86-64-posix)",
    )
    fm.add_argument("-o", "--output", required=True, help="the .fmu file to write")
    fm.add_argument("--anim-graph", help="animation graph JSON (default: the shipped humanoid graph)")
    fm.add_argument(
        "--param",
        type=_param,
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="bake in a controller parameter default (repeatable), e.g. --param walk_speed=1.2",
    )
    fm.set_defaults(func=_export_fmu)
    return parser


def _anim_validate(args: argparse.Namespace) -> int:
    from npc_sdk.anim_graph import load_graph

    g = load_graph(args.file)
    if not g.accepts_commands():
        names = ", ".join(g.states[i].name for i in g.reachable())
        print(
            f"npc-sdk: error: {args.file}: no state the graph reaches ({names}) is interruptible, so it "
            'never accepts a command: make one of them "interruptible": true',
            file=sys.stderr,
        )
        return 1
    print(f"OK: {args.file}: graph {g.name!r}, {len(g.states)} states, {len(g.transitions)} transitions")
    return 0


def _anim_simulate(args: argparse.Namespace) -> int:
    from npc_sdk.anim_graph import load_graph
    from npc_sdk.runtime.controller import ControllerParams
    from npc_sdk.runtime.timeline import format_timeline, simulate_schedule

    graph = load_graph(args.graph) if args.graph else None
    params = ControllerParams.from_dict(dict(args.param), file="--param")

    tl = simulate_schedule(
        args.commands, hold=args.hold, dt=args.dt, params=params, graph=graph, tail=args.tail
    )
    print(format_timeline(tl, every=max(1, args.every), summary=args.summary))
    if args.plot:
        from npc_sdk.plotting import plot_timeline

        print(f"plot written to {plot_timeline(tl, args.plot)}")
    return 0


def _scene_generate(args: argparse.Namespace) -> int:
    from npc_sdk.sim_reference.scene_io import write_generated_city, write_generated_level

    if args.kind == "city":
        out, scene = write_generated_city(args.size, args.height, args.seed, args.output)
    else:
        out, scene = write_generated_level(args.kind, args.seed, args.output)
    print(f"wrote {out}: {scene.name}, {len(scene.solids)} solids, {len(scene.spawns)} spawn regions")
    return 0


def _scene_validate(args: argparse.Namespace) -> int:
    from npc_sdk.sim_reference.scene import load_scene
    from npc_sdk.sim_reference.scene_io import check_scene_runs

    s = load_scene(args.file)
    size = f"{s.width:g} x {s.depth:g} x {s.height:g} m"
    spawn_cells, nodes = check_scene_runs(s)
    print(
        f"OK: {args.file}: scene {s.name!r}, {size}, {len(s.solids)} solids, {nodes} walkable cells, "
        f"{spawn_cells} open ground cells in {len(s.spawns)} spawn regions"
    )
    return 0


def _scene_render(args: argparse.Namespace) -> int:
    from npc_sdk.sim_reference.scene_io import render_with_episode

    if args.floors:
        if args.episode:
            print("npc-sdk scene render: --floors draws no episode; leave out --episode", file=sys.stderr)
            return 2
        from npc_sdk.sim_reference.scene_io import render_floor_panels

        print(f"wrote {render_floor_panels(args.scene, args.output)}")
        return 0
    out, record = render_with_episode(
        args.scene,
        args.output,
        episode=args.episode,
        seed=args.seed,
        difficulty=args.difficulty,
        full=args.full,
        save_episode=args.save_episode,
    )
    if record is not None:
        print(
            f"episode: {record['difficulty']} task, seed {record['seed']}, "
            f"{'success' if record['success'] else 'no success'} after {record['decisions']} decisions, "
            f"walked {record['path_length']:.1f} m (shortest path {record['shortest_path']:.1f} m)"
        )
    print(f"wrote {out}")
    return 0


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
    if args.address is not None and args.backend != "ray":
        print("npc-sdk train: --address is for --backend ray", file=sys.stderr)
        return 2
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

    if args.agent == "policy" and args.source is None:
        print("npc-sdk eval: a RUN_OR_CHECKPOINT is needed (or --agent astar)", file=sys.stderr)
        return 2
    if args.agent != "policy" and args.source is not None:
        print(f"npc-sdk eval: --agent {args.agent} takes no RUN_OR_CHECKPOINT", file=sys.stderr)
        return 2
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


def _bounded_int(lo: int, hi: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is outside [{lo}, {hi}]")
        return value

    return parse


def _bounded_float(lo: float, hi: float, *, lo_open: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        left = "(" if lo_open else "["
        if not (math.isfinite(value) and (value > lo if lo_open else value >= lo) and value <= hi):
            raise argparse.ArgumentTypeError(f"{value:g} is outside {left}{lo:g}, {hi:g}]")
        return value

    return parse


def _play(args: argparse.Namespace) -> int:
    try:
        from npc_sdk.sim_reference.play import play
        from npc_sdk.sim_reference.render import render_trips
        from npc_sdk.sim_reference.scene import load_scene
        from npc_sdk.sim_reference.world import World
    except ImportError as e:
        raise NpcSdkError(
            f"npc-sdk play runs the reference sim, which needs the train extra ({e.name} is missing): "
            "pip install 'npc-sdk[train]'"
        ) from None
    results = play(
        args.policy,
        args.scene,
        args.npcs,
        args.seconds,
        args.seed,
        args.difficulty,
        args.props,
        prop_layout=args.prop_layout,
    )
    scene = load_scene(args.scene)
    done = sum(r["success"] for r in results)
    out = render_trips(
        scene,
        World.from_scene(scene).heightfield,
        args.output,
        results,
        title=f"{len(results)} NPCs driven by the npc-sdk runtime on {scene.name}: {done} reached their goal",
    )
    for r in results:
        state = (
            f"reached its goal in {r['seconds']:.1f} s"
            if r["success"]
            else f"{r['distance']:.1f} m from its goal after {args.seconds:g} s"
        )
        props, replans, blocked = len(r["obstacles"]), r["replans"], r["blocked"]
        print(
            f"{r['name']}: {state} ({props} prop{'' if props == 1 else 's'} on its way, "
            f"{replans} new route{'' if replans == 1 else 's'}"
            + (f", {blocked} of them around a place it was blocked at" if blocked else "")
            + ")"
        )
    print(f"{done} of {len(results)} NPCs reached their goal; wrote {out}")
    return 0


def _vectors(args: argparse.Namespace) -> int:
    from npc_sdk.runtime.vectors import make_vectors, replay

    if args.check:
        errors = replay(args.dir)
        for e in errors[:50]:
            print(e, file=sys.stderr)
        print(f"{args.dir}: {'every golden vector replays' if not errors else f'{len(errors)} mismatches'}")
        return 1 if errors else 0
    for path in make_vectors(args.dir, args.policy):
        print(f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB)")
    return 0


def _export(args: argparse.Namespace) -> int:
    from npc_sdk.export.onnx import export_policy

    r = export_policy(args.source, args.output, int8=args.int8, opset=args.opset)
    kind = "the float model it was made from" if r.int8_path else f"wrote {r.path}"
    print(
        f"{kind} ({r.bytes / 2**20:.1f} MiB, opset {r.opset}, IR {r.ir_version}); onnx.checker passed; "
        f"torch parity: max |diff| {r.max_abs_diff:.2g}"
    )
    if r.int8_path:
        print(
            f"wrote {r.int8_path} (int8, {r.int8_bytes / 2**20:.1f} MiB, "
            f"{r.bytes / r.int8_bytes:.1f}x smaller); "
            f"greedy-command agreement {r.int8_agreement:.3f} on held-out scene observations "
            f"({r.int8_decisive_agreement:.3f} where the float model's top two logits differ by >= 0.5; "
            f"mean logit error {r.int8_mean_logit_error:.3f}); "
            f"speed {r.int8_speedup:.2f}x the float model (batch 128, 1 thread)"
        )
        if r.int8_agreement < 0.99:
            print(
                f"warning: the int8 model picks another command than the float model on "
                f"{100 * (1 - r.int8_agreement):.1f} % of held-out observations; measure it with "
                f"`npc-sdk eval {r.int8_path}` before shipping it",
                file=sys.stderr,
            )
    return 0


def _build_capi(args: argparse.Namespace) -> int:
    if args.windows:
        from npc_sdk.native.windows import build_capi_windows

        lib = build_capi_windows(args.output)
        print(
            f"wrote {lib}, {lib.parent / 'libnpc_sdk.dll.a'}, {lib.parent / 'npc_sdk.h'} and onnxruntime.dll"
        )
        return 0
    if args.python:
        from npc_sdk.runtime.capi import build_capi
    else:
        from npc_sdk.native import build_capi

    lib = build_capi(args.output)
    print(f"wrote {lib}, {lib.parent / 'npc_sdk.h'} and {lib.parent / 'npc_sdk_env.sh'}")
    return 0


def _export_fmu(args: argparse.Namespace) -> int:
    if args.win64 and not args.native:
        print("error: --win64 builds the native FMU's Windows binary: add --native", file=sys.stderr)
        return 2
    if args.native:
        from npc_sdk.export.fmu_native import build_native_fmu

        out = build_native_fmu(args.output, args.anim_graph, dict(args.param), win64=args.win64)
    else:
        from npc_sdk.export.fmu import build_fmu

        out = build_fmu(args.output, args.anim_graph, dict(args.param))
    print(f"wrote {out} ({out.stat().st_size / 1024:.0f} KiB)")
    return 0


_DISTRIBUTIONS = {"yaml": "pyyaml"}
"""Imported modules whose distribution has another name."""


def _extra_of(module: str) -> str:
    """The pyproject extra that brings ``module`` (the package's own metadata says; ``all`` when none
    does, or when the metadata is missing, as in a source tree that was never installed)."""
    import importlib.metadata
    import re

    wanted = _DISTRIBUTIONS.get(module, module).lower().replace("_", "-")
    try:
        requires = importlib.metadata.requires("npc-sdk") or []
    except importlib.metadata.PackageNotFoundError:
        return "all"
    for req in requires:
        name = re.match(r"[A-Za-z0-9_.-]+", req)
        extra = re.search(r"""extra\s*==\s*["']([^"']+)["']""", req)
        if name and extra and name.group(0).lower().replace("_", "-") == wanted and extra.group(1) != "all":
            return extra.group(1)
    return "all"


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args))
    except KeyboardInterrupt:  # Ctrl-C (or SIGTERM in training) where no stop was more graceful
        print(f"npc-sdk {args.command}: interrupted", file=sys.stderr)
        return 130
    except NpcSdkError as e:
        print(f"npc-sdk: error: {e}", file=sys.stderr)
        return 1
    except OSError as e:  # an output path that is read-only, a file where a folder goes, a full disk...
        where = e.filename if e.filename is not None else "a file"
        print(f"npc-sdk: error: {where}: cannot be written or read: {e.strerror or e}", file=sys.stderr)
        return 1
    except ModuleNotFoundError as e:  # a base install (pip install npc-sdk) running a training-side command
        extra = _extra_of((e.name or "").split(".")[0])
        print(
            f"npc-sdk: error: {args.command} needs {e.name}, which is not installed: "
            f"pip install 'npc-sdk[{extra}]'",
            file=sys.stderr,
        )
        return 1


if __name__ == "__main__":
    sys.exit(main())
