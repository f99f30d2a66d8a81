"""What the commands' parsers share: argument types with bounds, the help formatter and the options
several commands take (through argparse ``parents=``). The bounds of options that set a config field
come from that field (``train.config.bound``), so a flag refuses what its field refuses."""

from __future__ import annotations

import argparse
import math

from npc_sdk.task_params import PROP_LAYOUTS
from npc_sdk.train.config import bound

LEVEL_KINDS = ("rooms", "compound", "terraces", "jumpstairs")
"""The level generators ``scene generate --kind`` offers (``sim_reference.levels.LEVEL_KINDS``)."""

SCENE = (
    "scene file, bundled name (city, playground), city:SEED (a generated city) or KIND:SEED (rooms, "
    "compound, terraces, jumpstairs: a generated level)"
)
"""What a ``--scene`` takes."""


class DefaultsHelp(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where it has none (no "(default: None)")."""

    def _get_help_string(self, action):
        if action.default is None or action.default is argparse.SUPPRESS:
            return action.help
        return super()._get_help_string(action)


def bounded_int(lo: int, hi: int):
    """An argparse type: an integer in [lo, hi]."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"{value} is outside [{lo}, {hi}]")
        return value

    return parse


def bounded_float(lo: float, hi: float, *, lo_open: bool = False):
    """An argparse type: a finite number in [lo, hi], or (lo, hi] with ``lo_open``."""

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


def command_list(text: str) -> list[int]:
    """An argparse type: comma-separated commands, as codes or names."""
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


def param(text: str) -> tuple[str, float]:
    """An argparse type: NAME=VALUE, a controller parameter."""
    name, sep, value = text.partition("=")
    if not sep:
        raise argparse.ArgumentTypeError(f"{text!r}: expected NAME=VALUE, e.g. walk_speed=1.2")
    try:
        return name.strip(), float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: {value!r} is not a number") from None


def listed(summary: str | None) -> dict:
    """``add_parser``'s keywords for a subcommand listed with ``summary`` (none when it is None: argparse
    lists a subparser that has a ``help``, even a None one)."""
    return {} if summary is None else {"help": summary}


def _parent() -> argparse.ArgumentParser:
    return argparse.ArgumentParser(add_help=False)


def seed(help: str, default: int | None = None) -> argparse.ArgumentParser:
    """``--seed``, bounded as the config's ``seed``."""
    p = _parent()
    p.add_argument("--seed", type=bounded_int(0, int(bound("seed"))), default=default, help=help)
    return p


def scene(help: str | None = None, default: str | None = None) -> argparse.ArgumentParser:
    """``--scene``: what it takes (``SCENE``), then ``help`` (what it defaults to)."""
    p = _parent()
    p.add_argument("--scene", default=default, help=f"{SCENE} ({help})" if help else SCENE)
    return p


def no_progress(help: str = "no progress bar") -> argparse.ArgumentParser:
    """``--no-progress``."""
    p = _parent()
    p.add_argument("--no-progress", action="store_true", help=help)
    return p


def workers(help: str) -> argparse.ArgumentParser:
    """``--workers``, bounded as the config's ``a3c.workers``."""
    p = _parent()
    p.add_argument("--workers", type=bounded_int(1, int(bound("a3c.workers"))), help=help)
    return p


def max_minutes(help: str) -> argparse.ArgumentParser:
    """``--max-minutes``: a positive number of minutes."""
    p = _parent()
    p.add_argument("--max-minutes", type=bounded_float(0, 10**6, lo_open=True), help=help)
    return p


def props(help: str, default: int | None = None) -> argparse.ArgumentParser:
    """``--props``, bounded as the config's ``env.route_props``."""
    p = _parent()
    p.add_argument("--props", type=bounded_int(0, int(bound("env.route_props"))), default=default, help=help)
    return p


PROP_LAYOUT_HELP = (
    "route: on the route's ground cells, 3 m apart, away from links; choke: doorways, corridors, stair "
    "and ramp feet and tops, any floor; cluster: 2-3 touching boxes; wall: against walls beside the "
    "route; mixed: each prop one of these; choke_cluster: choke points and clusters (the hand-authored "
    "suite's test); block: a cluster that shuts the route's way where another way exists, so the NPC is "
    "blocked and the host plans around it; any: each prop one of all five kinds (the real-level "
    "training layout)"
)


def prop_layout(default: str | None = None, default_help: str = "") -> argparse.ArgumentParser:
    """``--prop-layout``: where the props stand (``task_params.PROP_LAYOUTS``); ``default_help`` says
    what a missing one means, where the formatter does not print the default."""
    p = _parent()
    p.add_argument(
        "--prop-layout",
        choices=PROP_LAYOUTS,
        default=default,
        help=f"where the props stand{default_help}: {PROP_LAYOUT_HELP}",
    )
    return p


def controller_params(help: str) -> argparse.ArgumentParser:
    """``--param NAME=VALUE``, repeatable."""
    p = _parent()
    p.add_argument("--param", type=param, action="append", default=[], metavar="NAME=VALUE", help=help)
    return p
