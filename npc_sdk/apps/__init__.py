"""What the commands build from the SDK's parts: the host loop of ``npc-sdk play`` (:mod:`.play`: the
npc-sdk runtime driving NPCs, the reference sim standing in for the engine; the template of a host
loop) and the work of ``npc-sdk scene`` (:mod:`.scenes`). Neither is the simulator nor the runtime:
they use both."""
