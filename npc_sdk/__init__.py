"""npc-sdk: two-level navigation control for animated NPCs (Gomes et al.).

Level 1 is a neural policy that picks one of six commands from ray-cast and linear sensors; level 2 is
a character controller driven by a data-driven animation graph. See ``spec/`` for the contracts.
"""

__version__ = "0.1.0"
