/* libnpc_runtime: npc-sdk's native runtime core, C99, libc and libm only.
 *
 * This part: level 2 of the two-level loop, the character controller and the animation-graph
 * player, with the same arithmetic as npc_sdk/runtime/controller.py and anim_graph/player.py
 * (spec/commands.md, spec/anim_graph.md). Its contract comes from the JSON document that
 * `npc-sdk export` writes beside a model (X.npc.json: controller_params, anim_graph, commands).
 *
 * Memory: npc_controller_create allocates; reset, step and sync_planar allocate nothing.
 * Threads: a controller is one character's state and is not locked: use each handle from one
 * thread at a time. Distinct handles share nothing and may run on different threads.
 * Errors: every call returns an NPC_RT_* code; a failing call changes nothing, and
 * npc_controller_error() says why (create writes its reason into the caller's buffer). */
#ifndef NPC_RUNTIME_H
#define NPC_RUNTIME_H

#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

#define NPC_RT_OK 0
#define NPC_RT_ERR_ARGUMENT 1 /* a NULL pointer */
#define NPC_RT_ERR_RANGE 2    /* a value out of range: NaN or infinite inputs, dt outside (0, 1], bad codes */
#define NPC_RT_ERR_CONTRACT 3 /* the contract document is not valid JSON or breaks the contract */
#define NPC_RT_ERR_INTERNAL 5 /* out of memory */

#define NPC_RT_MAX_EVENTS 32 /* animation events reported per step; more are counted, not listed */
#define NPC_RT_NO_COMMAND (-1)

typedef struct npc_controller npc_controller; /* opaque */

typedef struct {
    double time;          /* s of simulated time (fixed ticks run) */
    double x, y, z, yaw;  /* m, rad in (-pi, pi] */
    double vx, vy, vz;    /* m/s */
    double yaw_rate;      /* rad/s */
    double height;        /* h_t of the animation status: the feet's height (m) */
    double anim_time;     /* normalised time in the state's clip, [0, 1] */
    double blend_weight;  /* weight of the clip against the previous state's, 1 once blended */
    int grounded;         /* g_t: 1 on a floor */
    int accepted_command; /* the command the animation accepted last, -1 none */
    int anim_state;       /* state id: its index in the graph's "states" */
    int previous_state;   /* the state blended from, -1 once the blend is done */
    int ticks;            /* fixed ticks run by the call */
    int event_count;      /* animation events fired during the call (all of them) */
    int events[NPC_RT_MAX_EVENTS]; /* the first NPC_RT_MAX_EVENTS of them, as event ids */
} npc_controller_state;

const char *npc_runtime_version(void);

/* A controller from the contract document (`length` bytes of JSON text: an X.npc.json, or any
 * object with controller_params, anim_graph and commands), at rest at the origin. On failure *out
 * is NULL and `error` (may be NULL) holds the reason with the JSON path of the bad field. */
int npc_controller_create(const char *contract_json, size_t length, npc_controller **out, char *error,
                          size_t error_size);
void npc_controller_destroy(npc_controller *controller);
const char *npc_controller_error(const npc_controller *controller); /* "" when the last call succeeded */

/* At rest, grounded, at the pose, in the graph's initial state (state filled when not NULL). */
int npc_controller_reset(npc_controller *controller, double x, double y, double z, double yaw,
                         npc_controller_state *state);
/* Advance by dt s in (0, 1] under command (0..5, or -1 for none) over the support height (m). */
int npc_controller_step(npc_controller *controller, int command, double support_height, double dt,
                        npc_controller_state *state);
/* The host's resolved planar position, and velocity when `velocity` (2 doubles) is not NULL. */
int npc_controller_sync_planar(npc_controller *controller, double x, double y, const double *velocity);
int npc_controller_state_get(const npc_controller *controller, npc_controller_state *state);

/* Names: a state's name and clip, an event id's name (NULL when out of range). */
int npc_controller_state_count(const npc_controller *controller);
const char *npc_controller_state_name(const npc_controller *controller, int state);
const char *npc_controller_clip(const npc_controller *controller, int state);
int npc_controller_event_count(const npc_controller *controller);
const char *npc_controller_event_name(const npc_controller *controller, int event);

#ifdef __cplusplus
}
#endif
#endif
