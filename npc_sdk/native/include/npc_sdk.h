/* npc-sdk C ABI: run exported npc-sdk policies (the two-level loop of NpcGroup) from C and C++ hosts.
 *
 * Plain C99. Every function but the three string queries returns an NPC_* status code (NPC_OK on
 * success) and gives values through out-parameters (*_out, written only on success); a failing call
 * changes nothing and npc_last_error() tells why, per thread. Parameters are [in] unless marked [out];
 * pointers are borrowed for the call unless a comment says otherwise. Groups are opaque handles.
 * Coordinates are metres, z is up (right-handed), angles are radians (yaw around +z from +x,
 * counter-clockwise). See spec/c_abi.md ("Conventions"), spec/hosting.md and spec/commands.md.
 */
#ifndef NPC_SDK_H
#define NPC_SDK_H

#include <stdint.h>

/* NPC_API marks the library's exported functions: everything else is hidden (-fvisibility=hidden),
   so the core's internals never clash with an engine's symbols. The library's own build defines
   NPC_BUILD; a Windows host importing the DLL does not. NPC_STATIC (the FMU, which compiles the
   sources into its own binary) exports none of them. */
#if defined(NPC_STATIC)
#define NPC_API
#elif defined(_WIN32)
#if defined(NPC_BUILD)
#define NPC_API __declspec(dllexport)
#else
#define NPC_API __declspec(dllimport)
#endif
#elif defined(__GNUC__)
#define NPC_API __attribute__((visibility("default")))
#else
#define NPC_API
#endif

/* NPC_DEPRECATED marks a function kept for binary compatibility and removed in 2.0: the compiler warns
   at its calls (define NPC_NO_DEPRECATION_WARNINGS to keep them quiet). */
#if defined(NPC_NO_DEPRECATION_WARNINGS)
#define NPC_DEPRECATED
#elif defined(_MSC_VER)
#define NPC_DEPRECATED __declspec(deprecated)
#elif defined(__GNUC__)
#define NPC_DEPRECATED __attribute__((deprecated))
#else
#define NPC_DEPRECATED
#endif

#ifdef __cplusplus
extern "C" {
#endif

#define NPC_OK 0
#define NPC_ERR_ARGUMENT 1 /* a NULL pointer, an unknown handle or NPC id, a negative count */
#define NPC_ERR_RANGE 2    /* a value out of range: NaN or infinite sensors, dt outside (0, 1], bad codes */
#define NPC_ERR_CONTRACT 3 /* the model's contract does not match this runtime (version, tensors) */
#define NPC_ERR_IO 4       /* a file that cannot be read */
#define NPC_ERR_INTERNAL 5 /* anything else; npc_last_error() has the details */

/* The contract's constants, generated from the Python source: NPC_CONTRACT_VERSION, the commands
   (NPC_COMMAND_*), object codes (NPC_CODE_*), NPC_IMAGE_SIZE, the link kinds of a route waypoint
   (NPC_LINK_*), the controller parameters with defaults and ranges, the route constants and
   NPC_PHASE_STEP, the default decision phases' step. */
#include "npc_contract.h"

#define NPC_MAX_EVENTS 32 /* animation events listed per frame in npc_output; more are counted */

typedef struct npc_group npc_group; /* opaque */

/* What the host measured for one NPC this frame. */
typedef struct {
    double x, y, z;            /* feet position after the host's physics */
    double support_height;     /* highest walkable top at or below feet + step_height */
    int32_t touch_wall;        /* 1 if the body touched a wall since the last frame */
    const uint8_t *visual;     /* NPC_IMAGE_SIZE * NPC_IMAGE_SIZE object codes, row-major; needed on
                                  frames where npc_deciding() says 1 for this NPC, else may be NULL;
                                  read during npc_update only */
    int32_t has_velocity;      /* 1: vx, vy hold the planar velocity the host's collisions left this
                                  frame (when they changed it; spec/observation.md); 0: none */
    double vx, vy;             /* m/s, read when has_velocity is 1 */
} npc_sensors;

/* What one NPC does this frame. */
typedef struct {
    int32_t id;
    int32_t command;           /* 0 forward .. 5 jump forward; -1 before the first decision */
    int32_t decided;           /* 1 on the frame the policy chose the command */
    double vx, vy, vz;         /* velocity (m/s) */
    double yaw, yaw_rate;      /* heading (rad) and yaw rate (rad/s) */
    double x, y, z;            /* the controller's pose after the frame */
    int32_t grounded;          /* animation status g_t */
    int32_t anim_state;        /* animation state id (index in the graph) */
    double anim_time;          /* normalised clip time, [0, 1] */
    int32_t accepted_command;  /* the command the controller executes */
    int32_t reached_goal;      /* 1 when the body touches the goal */
    int32_t previous_state;    /* the state blended from (npc_state_name), -1 once the blend is done */
    double blend_weight;       /* weight of anim_state's clip against previous_state's, 1 once blended */
    int32_t event_count;       /* animation events fired this frame (footsteps, jump_impulse, land, ...) */
    int32_t events[NPC_MAX_EVENTS]; /* the first NPC_MAX_EVENTS of them, as event ids (npc_event_name) */
    int32_t off_route;         /* route-guided: off its route at the last decision: plan a new one */
    int32_t blocked;           /* route-guided (1.3): stalled on its route at the last decision */
    double route_progress;     /* route-guided: metres along the route at the last decision */
    double blocked_at[3];      /* while blocked: the route's point it could not reach */
} npc_output;

NPC_API const char *npc_version(void);           /* npc-sdk version, e.g. "0.1.0" */
NPC_API const char *npc_contract_version(void);  /* contract version, e.g. "1.4.0" */
NPC_API const char *npc_last_error(void);        /* why the last failing call failed ("" if none) */

NPC_API int npc_group_create(const char *model_path, int32_t greedy, uint64_t seed, npc_group **out);
NPC_API int npc_group_destroy(npc_group *group);
NPC_API int npc_add(npc_group *group, double x, double y, double z, double yaw, double goal_x, double goal_y,
            double goal_z, int32_t *id_out);
/* npc_add with its route (route-guided policies): n >= 2 waypoints and their kinds as npc_set_route
   takes them. A refused route adds no NPC. */
NPC_API int npc_add_with_route(npc_group *group, double x, double y, double z, double yaw, double goal_x, double goal_y,
                       double goal_z, int32_t n, const double *waypoints, const int32_t *kinds, int32_t *id_out);
NPC_API int npc_remove(npc_group *group, int32_t id);
/* A new episode for NPC id: a new pose and goal, a fresh frame stack, reward and animation; its route
   becomes the straight line to the goal until npc_set_route gives one. It decides at its next update. */
NPC_API int npc_reset(npc_group *group, int32_t id, double x, double y, double z, double yaw, double goal_x,
              double goal_y, double goal_z);
/* Names from the group's animation graph: a state's name and its clip (from npc_output.anim_state or
   previous_state), an event's name (from npc_output.events). *name_out points into the group: valid
   until npc_group_destroy. NPC_ERR_RANGE for an index out of range. */
NPC_API int npc_state_name(npc_group *group, int32_t state, const char **name_out);
NPC_API int npc_clip_name(npc_group *group, int32_t state, const char **name_out);
NPC_API int npc_event_name(npc_group *group, int32_t event, const char **name_out);
/* 1 in *due_out when the next npc_update decides any NPC (npc_deciding says which). */
NPC_API int npc_decision_due(npc_group *group, int32_t *due_out);
/* 1 in *due_out when the next npc_update decides NPC id: cast its image this frame. */
NPC_API int npc_deciding(npc_group *group, int32_t id, int32_t *due_out);
/* Staggered decisions: NPC id decides phase seconds into each decision interval, phase in
   [0, interval). npc_add gives NPC k interval * fmod(k * NPC_PHASE_STEP, 1) (spread over the
   interval); every NPC decides at its first update whatever its phase. Phase 0 for all: every NPC
   decides on the same frame. NPC_ERR_RANGE outside [0, interval). */
NPC_API int npc_set_phase(npc_group *group, int32_t id, double phase);
NPC_API int npc_phase(npc_group *group, int32_t id, double *phase_out);
/* Advance all n NPCs (ids[i] with sensors[i]) by dt seconds; writes outputs[i] for ids[i]. n must be the
   group's NPC count. */
NPC_API int npc_update(npc_group *group, double dt, int32_t n, const int32_t *ids, const npc_sensors *sensors,
               npc_output *outputs);
/* Route-guided policies (contract >= 1.1): give NPC id the route of n >= 2 waypoints (x, y, z triples,
   start first, goal last) with the kind of link into each (kinds[0] is not used; NULL: every link
   walks). Replaces its route; its progress is searched afresh at the next decision. An NPC added without
   a route follows the straight line to its goal. NPC_ERR_CONTRACT when the policy is not route-guided;
   a refused route leaves the old one. */
NPC_API int npc_set_route(npc_group *group, int32_t id, int32_t n, const double *waypoints, const int32_t *kinds);
/* Deprecated, removed in 2.0: npc_update's outputs carry route status, the one place a host reads it
   (npc_output's off_route, route_progress, blocked and blocked_at). These polls answer the same values
   of NPC id's last decision (a new route clears the flags): 1 in *off_route_out when the host should
   plan a new route from where the NPC stands, and the metres along the route in *progress_out; and
   (contract >= 1.3) 1 in *blocked_out when it was on its route but had gained less than 0.5 m of it in
   4 s, with the route's point it could not reach in where_out (3 doubles; (0, 0, 0) otherwise). */
NPC_API NPC_DEPRECATED int npc_route_status(npc_group *group, int32_t id, int32_t *off_route_out, double *progress_out);
NPC_API NPC_DEPRECATED int npc_route_blocked(npc_group *group, int32_t id, int32_t *blocked_out, double *where_out);

#ifdef __cplusplus
}
#endif

#endif /* NPC_SDK_H */
