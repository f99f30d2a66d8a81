"""The ``npc-sdk`` command: parses arguments and dispatches to the packages. No logic of its own.

Each command is a row of ``COMMANDS`` (its name, a usage line, a one-line summary and the function
that adds its parser, in ``tools``, ``training`` or ``shipping``), as pip's ``commands_dict``; the
``--help`` epilog is made from that table. Options several commands take come from ``options``.

Every expected failure (a bad file, a bad value) is an :class:`~npc_sdk.errors.NpcSdkError`; it is
printed as one line on stderr and the command exits with status 1, never with a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from npc_sdk import __version__
from npc_sdk.cli import shipping, tools, training
from npc_sdk.cli.options import LEVEL_KINDS
from npc_sdk.errors import NpcSdkError

__all__ = ["COMMANDS", "EPILOG", "GROUPS", "LEVEL_KINDS", "Command", "build_parser", "main"]


@dataclass(frozen=True)
class Command:
    """One ``npc-sdk`` command: ``name`` (``"train"``, or ``"scene render"`` under a group), the
    ``usage`` and ``summary`` the epilog lists, and ``add(subparsers, name, help)``, which adds its
    parser (listed with ``help`` unless it is None) and sets its handler as ``func``."""

    name: str
    usage: str
    summary: str
    add: Callable[..., argparse.ArgumentParser]


COMMANDS: tuple[Command, ...] = (
    Command(
        "play",
        "play [POLICY.onnx]",
        "send NPCs across the city with the shipped route-guided policy, no training",
        shipping.add_play,
    ),
    Command(
        "anim validate", "anim validate FILE", "check an animation graph document", tools.add_anim_validate
    ),
    Command(
        "anim simulate",
        "anim simulate ...",
        "drive the character controller with a command schedule",
        tools.add_anim_simulate,
    ),
    Command(
        "scene generate",
        "scene generate ...",
        "build a procedural city (Fig. 8) or another kind of level",
        tools.add_scene_generate,
    ),
    Command("scene validate", "scene validate FILE", "check a scene document", tools.add_scene_validate),
    Command(
        "scene export",
        "scene export SCENE -o x.glb",
        "a scene as a binary glTF 2.0 mesh an engine loads (y up, a node per object code and kind)",
        tools.add_scene_export,
    ),
    Command(
        "scene import",
        "scene import LEVEL.glb -o level.json",
        "a level's triangle mesh (glTF, OBJ) as a scene: voxelised as Recast does, stairs and ramps fitted",
        tools.add_scene_import,
    ),
    Command(
        "scene level",
        "scene level SCENE -o x.npclevel",
        "the level file the native core senses in (heightfield, inclines, outlines; spec/level.md)",
        tools.add_scene_level,
    ),
    Command(
        "scene render",
        "scene render SCENE ...",
        "top-down picture of a scene, with an episode overlay (Fig. 11) or its floors",
        tools.add_scene_render,
    ),
    Command(
        "train",
        "train --preset guided ...",
        "train a policy: imitation of A*, A3C and the curriculum (guided, Table I)",
        training.add_train,
    ),
    Command(
        "eval",
        "eval RUN_OR_CHECKPOINT",
        "test phase: success with a 95 % interval, SPL, failure classes, Fig. 10 curve",
        training.add_eval,
    ),
    Command(
        "distill",
        "distill TEACHER.onnx --out RUN",
        "a smaller student trained on a policy's own action distributions (DAgger)",
        training.add_distill,
    ),
    Command(
        "plot",
        "plot RUN... -o fig.png",
        "training (Fig. 9) and test (Fig. 10) success curves of runs on one figure",
        training.add_plot,
    ),
    Command(
        "export",
        "export RUN -o p.onnx",
        "a trained policy as a self-describing ONNX model",
        shipping.add_export,
    ),
    Command(
        "export-fmu",
        "export-fmu -o ctl.fmu",
        "the character controller as an FMI 2.0 co-simulation FMU",
        shipping.add_export_fmu,
    ),
    Command(
        "build-capi",
        "build-capi -o DIR",
        "the runtime as a C shared library, native or --python (spec/c_abi/npc_sdk.h)",
        shipping.add_build_capi,
    ),
    Command(
        "vectors",
        "vectors [--check]",
        "write or replay the golden vectors of spec/vectors (recorded host frames)",
        shipping.add_vectors,
    ),
    Command(
        "reproduce",
        "reproduce ...",
        "train and test Table I and the A* baseline, write docs/results.md",
        training.add_reproduce,
    ),
)
"""Every command, in the order ``npc-sdk --help`` lists them."""

GROUPS = {
    "anim": ("animation graph tools", "Animation graph tools."),
    "scene": ("scene tools", "Scene tools (needs npc-sdk[train])."),
}
"""The commands that hold subcommands: their help and description."""


def _epilog(commands: Sequence[Command]) -> str:
    width = max(len(c.usage) for c in commands) + 2
    lines = ["commands:", *(f"  {c.usage:<{width}}{c.summary}" for c in commands)]
    lines += [
        "",
        "Run `npc-sdk COMMAND --help` for the options of each. Contracts: spec/ in the source tree.",
        "",
    ]
    return "\n".join(lines)


EPILOG = _epilog(COMMANDS)
"""The command list of ``npc-sdk --help``, made from ``COMMANDS``."""


def build_parser() -> argparse.ArgumentParser:
    """The ``npc-sdk`` parser: one subparser per row of ``COMMANDS`` (under its group's, for
    ``anim ...`` and ``scene ...``)."""
    parser = argparse.ArgumentParser(
        prog="npc-sdk",
        description="npc-sdk: two-level navigation control for animated NPCs "
        "(a neural policy picks commands; a character controller and an animation graph execute them).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"npc-sdk {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", help="one of the commands below")
    groups: dict[str, argparse._SubParsersAction] = {}
    for command in COMMANDS:
        group, _, name = command.name.rpartition(" ")
        where = sub
        if group:
            if group not in groups:
                _, description = GROUPS[group]
                p = sub.add_parser(group, description=description)
                groups[group] = p.add_subparsers(dest=f"{group}_command", metavar="SUBCOMMAND", required=True)
            where = groups[group]
        # A group lists its subcommands; the top level lists its commands once, in the epilog.
        command.add(where, name, command.summary.replace("%", "%%") if group else None)
    return parser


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
