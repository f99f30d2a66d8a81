/* Routes without the public checks and messages, for the group. Internal. */
#ifndef NPC_ROUTE_H
#define NPC_ROUTE_H

#include <stddef.h>

#include "npc_runtime.h"

/* npc_route_create with the reason in `error`; the code on failure. */
int route_new(int count, const double *waypoints, const int32_t *kinds, npc_route **out, char *error,
              size_t error_size);
void route_free(npc_route *route);
void route_tracker_reset(npc_route_tracker *tracker, const npc_route *route);

#endif
