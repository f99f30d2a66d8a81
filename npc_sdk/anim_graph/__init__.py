"""Data-driven animation graph: a JSON document, its validator and :class:`AnimPlayer`.

Depends on nothing but the standard library; ``spec/anim_graph.md`` is the format's contract.
"""

from npc_sdk.anim_graph.document import (
    FORMAT,
    VERSION,
    AnimGraph,
    Condition,
    Event,
    State,
    Transition,
    default_graph,
    load_graph,
    parse_graph,
)
from npc_sdk.anim_graph.player import AnimFrame, AnimPlayer
from npc_sdk.errors import AnimGraphError

__all__ = [
    "FORMAT",
    "VERSION",
    "AnimFrame",
    "AnimGraph",
    "AnimGraphError",
    "AnimPlayer",
    "Condition",
    "Event",
    "State",
    "Transition",
    "default_graph",
    "load_graph",
    "parse_graph",
]
