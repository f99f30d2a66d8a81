"""What a host game needs at play time. Imports only numpy and onnxruntime (and the standard library).

- :mod:`npc_sdk.runtime.contract`: the constants of the contract (commands, observation, reward).
- :mod:`npc_sdk.runtime.controller`: the level-2 character controller.
"""

from npc_sdk.runtime.contract import COMMANDS, CONTRACT_VERSION, NO_COMMAND, NUM_COMMANDS
from npc_sdk.runtime.controller import CharacterController, ControllerOutput, ControllerParams

__all__ = [
    "COMMANDS",
    "CONTRACT_VERSION",
    "NO_COMMAND",
    "NUM_COMMANDS",
    "CharacterController",
    "ControllerOutput",
    "ControllerParams",
]
