/* Internal to libnpc_runtime: what the inference backends need of the group. */
#ifndef NPC_GROUP_H
#define NPC_GROUP_H

#include "npc_runtime.h"

/* A group calling `policy` with `user`; `release(user)` when the group is destroyed (may be NULL). */
int group_create(const char *contract_path, npc_policy_fn policy, void *user, void (*release)(void *), int32_t greedy,
                 uint64_t seed, npc_group **out);
const npc_observation_spec *group_spec(const npc_group *group);
#include "error.h"
#define group_fail npc_fail /* the one error channel (error.h) */

#endif
