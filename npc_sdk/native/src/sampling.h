/* Command selection without argument checks, for the group's hot path. Internal. */
#ifndef NPC_SAMPLING_H
#define NPC_SAMPLING_H

#include "npc_runtime.h"

uint64_t sampler_next(npc_sampler *s);
int sample_command(npc_sampler *s, const float *probs, int count);
int greedy_command(const float *probs, int count);

#endif
