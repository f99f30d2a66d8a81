"""Play a policy in a Python game loop: the reference sim stands in for the engine.

The loop itself is :func:`npc_sdk.apps.play.play` (read it as the template of a host loop:
sensors in, ``NpcGroup.update``, the engine's physics, new routes on ``off_route`` and ``blocked``).
By default it plays the route-guided policy that ships with npc-sdk on hard tasks with 3 props on
each route, and writes one zoomed panel per NPC:

    .venv/bin/python examples/play_in_python_loop.py [POLICY.onnx] [--scene city] [--npcs 6] [-o play.png]

``npc-sdk play`` does the same.
"""

from __future__ import annotations

import sys

from npc_sdk.cli import main as npc_sdk

if __name__ == "__main__":
    raise SystemExit(npc_sdk(["play", *sys.argv[1:]]))
