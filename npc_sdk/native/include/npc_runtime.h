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
#include <stdint.h>

#include "npc_sdk.h"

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

NPC_API const char *npc_runtime_version(void);

/* A controller from the contract document (`length` bytes of JSON text: an X.npc.json, or any
 * object with controller_params, anim_graph and commands), at rest at the origin. On failure *out
 * is NULL and `error` (may be NULL) holds the reason with the JSON path of the bad field. */
NPC_API int npc_controller_create(const char *contract_json, size_t length, npc_controller **out, char *error,
                          size_t error_size);
NPC_API void npc_controller_destroy(npc_controller *controller);
NPC_API const char *npc_controller_error(const npc_controller *controller); /* "" when the last call succeeded */

/* At rest, grounded, at the pose, in the graph's initial state (state filled when not NULL). */
NPC_API int npc_controller_reset(npc_controller *controller, double x, double y, double z, double yaw,
                         npc_controller_state *state);
/* Advance by dt s in (0, 1] under command (0..5, or -1 for none) over the support height (m). */
NPC_API int npc_controller_step(npc_controller *controller, int command, double support_height, double dt,
                        npc_controller_state *state);
/* The host's resolved planar position, and velocity when `velocity` (2 doubles) is not NULL. */
NPC_API int npc_controller_sync_planar(npc_controller *controller, double x, double y, const double *velocity);
NPC_API int npc_controller_state_get(const npc_controller *controller, npc_controller_state *state);

/* Names: a state's name and clip, an event id's name (NULL when out of range). */
NPC_API int npc_controller_state_count(const npc_controller *controller);
NPC_API const char *npc_controller_state_name(const npc_controller *controller, int state);
NPC_API const char *npc_controller_clip(const npc_controller *controller, int state);
NPC_API int npc_controller_event_count(const npc_controller *controller);
NPC_API const char *npc_controller_event_name(const npc_controller *controller, int event);

/* ---- Observation (spec/observation.md, spec/route.md) and reward (spec/reward.md) ------------------
 * Built from the contract's observation, frame_stack, animation_status and route entries; the layout of
 * the linear frame is checked against observation.linear_fields. No call below allocates but
 * npc_route_create. */

#define NPC_RT_IMAGE_SIZE 30
#define NPC_RT_NUM_CODES 9       /* object codes 0..8; a code's value is code / 8 */
#define NPC_RT_NUM_LINK_KINDS 5  /* walk, step_up, jump_up, drop, gap_jump */
#define NPC_RT_ROUTE_SIZE 16     /* the route fields after L_t */
#define NPC_RT_MAX_LINEAR 64     /* room for one linear frame */
#define NPC_RT_MAX_WAYPOINTS 1000000
#define NPC_RT_MAX_COORDINATE 1e6 /* positions, goals, heights and waypoints lie within this (m) */
/* The blocked rule (contract 1.3, spec/route.md): less than BLOCKED_PROGRESS m of route progress in
   BLOCKED_SECONDS s while on the route; the blocked place lies BLOCKED_AHEAD m on from the progress. */
#define NPC_RT_BLOCKED_PROGRESS 0.5
#define NPC_RT_BLOCKED_SECONDS 4.0
#define NPC_RT_BLOCKED_AHEAD 1.0

typedef struct {
    int frame_stack;      /* T */
    int animation_status; /* L_t holds S_t = (g_t, h_t) */
    int route;            /* the route fields follow L_t */
    int linear_size;      /* F, floats in one linear frame */
    double distance_scale, height_scale, reward_clip, alpha;
    /* route-guided models (the contract's "route"): */
    double lookahead, link_horizon, route_distance_scale, route_height_scale, remaining_scale;
    double off_route_distance, off_route_height;
    double goal_horizon; /* m of route the goal fields look ahead at most; 0: the goal (contract 1.1) */
} npc_observation_spec;

/* The observation spec of the contract document (same input as npc_controller_create). */
NPC_API int npc_observation_spec_load(const char *contract_json, size_t length, npc_observation_spec *out, char *error,
                              size_t error_size);

typedef struct {
    double x, y, z;                /* the feet */
    double goal_x, goal_y, goal_z; /* the goal's base point */
    double yaw, reward;            /* heading (rad); r_t of the previous decision */
    int grounded, touch_wall, touch_goal;
    int previous_command; /* a_{t-1}: 0..5, or -1 at the episode's start */
} npc_linear_input;

/* L_t without the route fields: linear_size - (route ? NPC_RT_ROUTE_SIZE : 0) floats into `out`. */
NPC_API int npc_linear_frame(const npc_observation_spec *spec, const npc_linear_input *input, float *out);
/* I_t: 900 object codes (row-major 30 x 30, each 0..8) to their values. Nothing is written on error. */
NPC_API int npc_visual_frame(const int *codes, float *out);

typedef struct npc_route npc_route; /* opaque: waypoints and link kinds, with their arc lengths */

typedef struct {
    int segment;         /* waypoint segment to segment + 1 holds the progress point */
    double progress;     /* m along the route */
    double target[3];    /* the lookahead target */
    int next_kind;       /* the next link that is not a walk, within link_horizon (walk: none) */
    double next_distance;
    double next_end[3];  /* where that link lands */
    double remaining;    /* m of route to the goal */
    int off_route;
    int has_goal;        /* more than goal_horizon of route remains: the goal fields point at goal */
    double goal[3];      /* the route goal, goal_horizon m on along the route (when has_goal) */
    int blocked;         /* on the route, but stalled: the host should plan around blocked_at */
    double blocked_at[3]; /* the route's point BLOCKED_AHEAD m on from the progress (when blocked) */
} npc_route_features;

typedef struct {
    const npc_route *route;
    int segment;
    double progress;
    int started;
    double anchor;  /* the progress the stall is timed from */
    double stalled; /* seconds since the progress last gained BLOCKED_PROGRESS past the anchor */
} npc_route_tracker;

/* `count` >= 2 waypoints (x, y, z each) and one link kind per waypoint (kinds[0] unused; NULL: walks). */
NPC_API int npc_route_create(int count, const double *waypoints, const int *kinds, npc_route **out, char *error,
                     size_t error_size);
NPC_API void npc_route_destroy(npc_route *route);
NPC_API double npc_route_length(const npc_route *route);
NPC_API void npc_route_tracker_reset(npc_route_tracker *tracker, const npc_route *route);
/* Move the progress to the feet at (x, y, z) and give the features; `elapsed` seconds passed since the
   previous update (the blocked rule times them; 0 never blocks). */
NPC_API int npc_route_tracker_update(npc_route_tracker *tracker, const npc_observation_spec *spec, double x, double y,
                             double z, double elapsed, npc_route_features *out);
/* The NPC_RT_ROUTE_SIZE route fields of one frame, directions in the NPC's frame. */
NPC_API int npc_route_frame(const npc_observation_spec *spec, const npc_route_features *features, double x, double y,
                    double z, double yaw, float *out);

/* Eq. 2: R_t = max(min_{i<t} D_i - D_t, 0) - alpha + 100 T_g. */
typedef struct {
    double alpha, best;
} npc_reward;
NPC_API int npc_reward_reset(npc_reward *reward, double alpha, double distance);
NPC_API int npc_reward_step(npc_reward *reward, double distance, int touched_goal, double *out);
/* Whether the agent's cylinder (feet at agent, radius, height) overlaps the goal's (base at goal). */
NPC_API int npc_touches_goal(const double *agent, const double *goal, double radius, double height);

/* ---- Command selection (spec/c_abi.md, "Sampling") ------------------------------------------------
 * SplitMix64 words; u = (word >> 11) * 2^-53; the command is the first k whose running sum of the
 * probabilities (as doubles, in order) exceeds u times their sum. The Python runtime's
 * npc_sdk.runtime.sampling.CommandSampler gives the same commands from the same seed. */

typedef struct {
    uint64_t state;
} npc_sampler;

NPC_API void npc_sampler_seed(npc_sampler *sampler, uint64_t seed);
NPC_API uint64_t npc_sampler_next(npc_sampler *sampler);
/* A command drawn from `count` non-negative probabilities. */
NPC_API int npc_sample_command(npc_sampler *sampler, const float *probs, int count);
/* The most likely command (the first of equal ones), as argmax. */
NPC_API int npc_greedy_command(const float *probs, int count);

/* ---- The group (spec/c_abi/npc_sdk.h) with the host's own inference ------------------------------
 * npc_sdk.h's functions (npc_add, npc_update, npc_set_route, ...) run here on the native core. A group
 * made by npc_group_create_hosted calls the host's `policy` once per decision frame with the stacked
 * inputs of its n NPCs in row order: `visual` n x T x 30 x 30 and `linear` n x T*F floats (the model's
 * two inputs, spec/onnx.md); it writes n x 6 command probabilities into `probs` and returns 0 (any
 * other value fails the npc_update, which then changes nothing). Feed-forward policies only. */

typedef int (*npc_policy_fn)(void *user, int32_t n, const float *visual, const float *linear, float *probs);

/* A group from the contract document at `contract_path` (the X.npc.json beside an exported model). */
NPC_API int npc_group_create_hosted(const char *contract_path, npc_policy_fn policy, void *user, int32_t greedy,
                            uint64_t seed, npc_group **out);

#ifdef __cplusplus
}
#endif
#endif
