"""The reference simulation npc-sdk trains on: scenes, a layered 2.5D world, sensors and a gymnasium env.

Needs the ``train`` extra (pymunk, numba, gymnasium). It drives agents with
:mod:`npc_sdk.runtime.controller` and builds observations with :mod:`npc_sdk.runtime.observation`.
"""

import gymnasium

ENV_ID = "npc_sdk/Nav-v0"
if ENV_ID not in gymnasium.registry:
    gymnasium.register(ENV_ID, entry_point="npc_sdk.sim_reference.env:NavEnv")
