"""What a host game needs at play time. Imports only numpy and onnxruntime (and the standard library).

- :mod:`npc_sdk.runtime.contract`: the constants of the contract (commands, observation, reward).
- :mod:`npc_sdk.runtime.controller`: the level-2 character controller.
- :mod:`npc_sdk.runtime.route`: level 0, routes and the progress along them.
- :mod:`npc_sdk.runtime.policy`, :mod:`npc_sdk.runtime.group`: an exported policy, and the two-level
  loop for many NPCs (``NpcGroup.from_default_policy()`` plays the shipped route-guided policy).
"""

from typing import TYPE_CHECKING

from npc_sdk.runtime.contract import COMMANDS, CONTRACT_VERSION, LINK_KINDS, NO_COMMAND, NUM_COMMANDS
from npc_sdk.runtime.controller import CharacterController, ControllerOutput, ControllerParams

_LAZY = {
    "NpcGroup": "npc_sdk.runtime.group",
    "NpcOutput": "npc_sdk.runtime.group",
    "NpcSensors": "npc_sdk.runtime.group",
    "CommandSampler": "npc_sdk.runtime.sampling",
    "OnnxPolicy": "npc_sdk.runtime.policy",
    "Route": "npc_sdk.runtime.route",
    "RouteParams": "npc_sdk.runtime.route",
    "RouteTracker": "npc_sdk.runtime.route",
}
"""Names imported on first use: they need numpy, and the controller FMU carries this package with the
standard library alone."""

if TYPE_CHECKING:  # what IDEs and type checkers see of the lazy names (the same objects)
    from npc_sdk.runtime.group import NpcGroup, NpcOutput, NpcSensors
    from npc_sdk.runtime.policy import OnnxPolicy
    from npc_sdk.runtime.route import Route, RouteParams, RouteTracker
    from npc_sdk.runtime.sampling import CommandSampler


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'npc_sdk.runtime' has no attribute {name!r}")


__all__ = [
    "COMMANDS",
    "CONTRACT_VERSION",
    "LINK_KINDS",
    "NO_COMMAND",
    "NUM_COMMANDS",
    "CharacterController",
    "CommandSampler",
    "ControllerOutput",
    "ControllerParams",
    "NpcGroup",
    "NpcOutput",
    "NpcSensors",
    "OnnxPolicy",
    "Route",
    "RouteParams",
    "RouteTracker",
]
