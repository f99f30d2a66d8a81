"""The ``npc-sdk`` command: parses arguments and dispatches to the packages. No logic of its own.

Every expected failure (a bad file, a bad value) is an :class:`~npc_sdk.errors.NpcSdkError`; it is
printed as one line on stderr and the command exits with status 1, never with a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from npc_sdk import __version__
from npc_sdk.errors import NpcSdkError

EPILOG = """\
commands:
  anim validate FILE        check an animation graph document
  anim simulate ...         drive the character controller with a command schedule

Run `npc-sdk COMMAND --help` for the options of each. Contracts: spec/ in the source tree.
"""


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
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    s.add_argument(
        "--commands",
        type=_command_list,
        required=True,
        help="comma-separated commands: codes 0 forward, 1 backward, 2 turn_left, 3 turn_right, "
        "4 jump, 5 jump_forward, -1 none; or their names",
    )
    s.add_argument("--hold", type=float, default=0.5, help="seconds each command is held")
    s.add_argument("--dt", type=float, default=0.02, help="host frame time in seconds")
    s.add_argument("--tail", type=float, default=1.0, help="seconds of no command at the end")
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
    s.add_argument("--every", type=int, default=1, help="print every Nth frame")
    s.add_argument("--summary", action="store_true", help="print only the state segments and events")
    s.set_defaults(func=_anim_simulate)
    return parser


def _anim_validate(args: argparse.Namespace) -> int:
    from npc_sdk.anim_graph import load_graph

    g = load_graph(args.file)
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


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args))
    except NpcSdkError as e:
        print(f"npc-sdk: error: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
