"""The reference simulation npc-sdk trains on: scenes, a layered 2.5D world, sensors and a gymnasium env.

Needs the ``train`` extra (pymunk, numba, gymnasium). It drives agents with
:mod:`npc_sdk.runtime.controller` and builds observations with :mod:`npc_sdk.runtime.observation`.
"""
