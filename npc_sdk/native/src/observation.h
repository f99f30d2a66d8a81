/* Internal to libnpc_runtime: the observation spec of a parsed contract document. */
#ifndef NPC_OBSERVATION_H
#define NPC_OBSERVATION_H

#include "check.h"
#include "json.h"
#include "npc_runtime.h"

int obs_spec_load(checker *c, const json_value *doc, npc_observation_spec *out);
/* Whether the agent's cylinder overlaps the goal's (npc_touches_goal without its checks). */
int touches_goal(const double *agent, const double *goal, double radius, double height);

#endif
