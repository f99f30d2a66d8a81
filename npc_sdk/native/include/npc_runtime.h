/* libnpc_runtime: npc-sdk's native runtime core, C99, libc and libm only.
 *
 * This part: level 2 of the two-level loop, the character controller and the animation-graph
 * player, with the same arithmetic as npc_sdk/runtime/controller.py and anim_graph/player.py
 * (spec/commands.md, spec/anim_graph.md). Its contract comes from the JSON document that
 * `npc-sdk export` writes beside a model (X.npc.json: controller_params, anim_graph, commands).
 *
 * One convention with npc_sdk.h (spec/c_abi.md, "Conventions"): every function returns an NPC_*
 * status code, and values come back through out-parameters (named *_out, written only on success);
 * a failing call changes nothing and npc_last_error() says why, per thread (the one error channel).
 * Parameters are [in] unless marked; pointers are borrowed for the call only unless a comment says
 * the callee keeps them; strings returned through out-parameters belong to the handle they came
 * from and live as long as it does.
 * Memory: npc_controller_create and npc_route_create allocate; nothing else does.
 * Threads: a controller is one character's state and is not locked: use each handle from one
 * thread at a time. Distinct handles share nothing and may run on different threads. */
#ifndef NPC_RUNTIME_H
#define NPC_RUNTIME_H

#include <stddef.h>
#include <stdint.h>

#include "npc_sdk.h"

#ifdef __cplusplus
extern "C" {
#endif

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
    int32_t grounded;         /* g_t: 1 on a floor */
    int32_t accepted_command; /* the command the animation accepted last, -1 none */
    int32_t anim_state;       /* state id: its index in the graph's "states" */
    int32_t previous_state;   /* the state blended from, -1 once the blend is done */
    int32_t ticks;            /* fixed ticks run by the call */
    int32_t event_count;      /* animation events fired during the call (all of them) */
    int32_t events[NPC_RT_MAX_EVENTS]; /* the first NPC_RT_MAX_EVENTS of them, as event ids */
} npc_controller_state;

/* A controller from the contract document: `length` bytes of JSON text (an X.npc.json, or any object
 * with controller_params, anim_graph and commands), read during the call only. [out] *out: the new
 * handle, at rest at the origin; destroy it with npc_controller_destroy. NPC_ERR_CONTRACT names the
 * JSON path of a bad field in npc_last_error(). */
NPC_API int npc_controller_create(const char *contract_json, size_t length, npc_controller **out);
/* Frees the handle (NULL: nothing to do). */
NPC_API int npc_controller_destroy(npc_controller *controller);

/* At rest, grounded, at the finite pose (m, rad), in the graph's initial state. [out] state_out: the
 * state after it (may be NULL). */
NPC_API int npc_controller_reset(npc_controller *controller, double x, double y, double z, double yaw,
                                 npc_controller_state *state_out);
/* Advance by dt s in (0, 1] under command (0..5, or -1 for none) over the finite support height (m).
 * [out] state_out (may be NULL). */
NPC_API int npc_controller_step(npc_controller *controller, int32_t command, double support_height, double dt,
                                npc_controller_state *state_out);
/* The host's resolved planar position (finite, m), and its planar velocity when `velocity` (2 finite
 * doubles, m/s) is not NULL. */
NPC_API int npc_controller_sync_planar(npc_controller *controller, double x, double y, const double *velocity);
/* [out] state_out: the state now. */
NPC_API int npc_controller_state_get(const npc_controller *controller, npc_controller_state *state_out);

/* The graph's names: [out] *count_out the number of states or of event names; [out] *name_out a
 * state's name or clip, or an event id's name (index 0..count-1, else NPC_ERR_RANGE), a string the
 * controller owns (valid until npc_controller_destroy). */
NPC_API int npc_controller_state_count(const npc_controller *controller, int32_t *count_out);
NPC_API int npc_controller_state_name(const npc_controller *controller, int32_t state, const char **name_out);
NPC_API int npc_controller_clip(const npc_controller *controller, int32_t state, const char **name_out);
NPC_API int npc_controller_event_count(const npc_controller *controller, int32_t *count_out);
NPC_API int npc_controller_event_name(const npc_controller *controller, int32_t event, const char **name_out);

/* ---- Observation (spec/observation.md, spec/route.md) and reward (spec/reward.md) ------------------
 * Built from the contract's observation, frame_stack, animation_status and route entries; the layout of
 * the linear frame is checked against observation.linear_fields. No call below allocates but
 * npc_route_create. */

#define NPC_RT_IMAGE_SIZE NPC_IMAGE_SIZE
#define NPC_RT_NUM_CODES NPC_NUM_CODES /* object codes 0..8; a code's value is code / 8 */
#define NPC_RT_NUM_LINK_KINDS NPC_NUM_LINK_KINDS /* walk, step_up, jump_up, drop, gap_jump */
#define NPC_RT_ROUTE_SIZE 16     /* the route fields after L_t */
#define NPC_RT_MAX_LINEAR 64     /* room for one linear frame */
#define NPC_RT_MAX_WAYPOINTS 1000000
#define NPC_RT_MAX_COORDINATE 1e6 /* positions, goals, heights and waypoints lie within this (m) */
/* The blocked rule (contract 1.3, spec/route.md): less than BLOCKED_PROGRESS m of route progress in
   BLOCKED_SECONDS s while on the route; the blocked place lies BLOCKED_AHEAD m on from the progress. */
#define NPC_RT_BLOCKED_PROGRESS NPC_BLOCKED_PROGRESS
#define NPC_RT_BLOCKED_SECONDS NPC_BLOCKED_SECONDS
#define NPC_RT_BLOCKED_AHEAD NPC_BLOCKED_AHEAD

typedef struct {
    int32_t frame_stack;      /* T */
    int32_t animation_status; /* L_t holds S_t = (g_t, h_t) */
    int32_t route;            /* the route fields follow L_t */
    int32_t linear_size;      /* F, floats in one linear frame */
    double distance_scale, height_scale, reward_clip, alpha;
    /* route-guided models (the contract's "route"): */
    double lookahead, link_horizon, route_distance_scale, route_height_scale, remaining_scale;
    double off_route_distance, off_route_height;
    double goal_horizon; /* m of route the goal fields look ahead at most; 0: the goal (contract 1.1) */
} npc_observation_spec;

/* The observation spec of the contract document (same input as npc_controller_create). [out] spec_out.
 * NPC_ERR_CONTRACT names the JSON path of a bad field in npc_last_error(). */
NPC_API int npc_observation_spec_load(const char *contract_json, size_t length, npc_observation_spec *spec_out);

typedef struct {
    double x, y, z;                /* the feet */
    double goal_x, goal_y, goal_z; /* the goal's base point */
    double yaw, reward;            /* heading (rad); r_t of the previous decision */
    int32_t grounded, touch_wall, touch_goal; /* 0 or 1 */
    int32_t previous_command; /* a_{t-1}: 0..5, or -1 at the episode's start */
} npc_linear_input;

/* L_t without the route fields. [out] out: linear_size - (route ? NPC_RT_ROUTE_SIZE : 0) floats. */
NPC_API int npc_linear_frame(const npc_observation_spec *spec, const npc_linear_input *input, float *out);
/* I_t: 900 object codes (row-major 30 x 30, each 0..8) to their values. [out] out: 900 floats,
 * written only on success. */
NPC_API int npc_visual_frame(const int32_t *codes, float *out);

typedef struct npc_route npc_route; /* opaque: waypoints and link kinds, with their arc lengths */

typedef struct {
    int32_t segment;     /* waypoint segment to segment + 1 holds the progress point */
    double progress;     /* m along the route */
    double target[3];    /* the lookahead target */
    int32_t next_kind;   /* the next link that is not a walk, within link_horizon (walk: none) */
    double next_distance;
    double next_end[3];  /* where that link lands */
    double remaining;    /* m of route to the goal */
    int32_t off_route;
    int32_t has_goal;    /* more than goal_horizon of route remains: the goal fields point at goal */
    double goal[3];      /* the route goal, goal_horizon m on along the route (when has_goal) */
    int32_t blocked;     /* on the route, but stalled: the host should plan around blocked_at */
    double blocked_at[3]; /* the route's point BLOCKED_AHEAD m on from the progress (when blocked) */
} npc_route_features;

typedef struct {
    const npc_route *route; /* borrowed: the route must outlive the tracker's use of it */
    int32_t segment;
    double progress;
    int32_t started;
    double anchor;  /* the progress the stall is timed from */
    double stalled; /* seconds since the progress last gained BLOCKED_PROGRESS past the anchor */
} npc_route_tracker;

/* A route of `count` in [2, NPC_RT_MAX_WAYPOINTS] waypoints (x, y, z each, finite, within 1e6 m) and
 * one link kind per waypoint (NPC_LINK_*; kinds[0] unused; NULL: every link walks), copied. [out]
 * *out: the new route; destroy it with npc_route_destroy. */
NPC_API int npc_route_create(int32_t count, const double *waypoints, const int32_t *kinds, npc_route **out);
/* Frees the route (NULL: nothing to do). */
NPC_API int npc_route_destroy(npc_route *route);
/* [out] *length_out: the route's length along its polyline (m). */
NPC_API int npc_route_length(const npc_route *route, double *length_out);
/* Start tracking `route` (borrowed: it must outlive the tracker's updates). */
NPC_API int npc_route_tracker_reset(npc_route_tracker *tracker, const npc_route *route);
/* Move the progress to the feet at (x, y, z) and give the features; `elapsed` seconds in [0, 1000]
   passed since the previous update (the blocked rule times them; 0 never blocks). [out] out. */
NPC_API int npc_route_tracker_update(npc_route_tracker *tracker, const npc_observation_spec *spec, double x, double y,
                                     double z, double elapsed, npc_route_features *out);
/* [out] out: the NPC_RT_ROUTE_SIZE route fields of one frame, directions in the NPC's frame. */
NPC_API int npc_route_frame(const npc_observation_spec *spec, const npc_route_features *features, double x, double y,
                            double z, double yaw, float *out);

/* Eq. 2: R_t = max(min_{i<t} D_i - D_t, 0) - alpha + 100 T_g. */
typedef struct {
    double alpha, best;
} npc_reward;
NPC_API int npc_reward_reset(npc_reward *reward, double alpha, double distance);
/* [out] *reward_out: R_t of the decision whose distance to the goal is `distance` (m). */
NPC_API int npc_reward_step(npc_reward *reward, double distance, int32_t touched_goal, double *reward_out);
/* [out] *touches_out: 1 when the agent's cylinder (feet at agent[3], radius, height) overlaps the
 * goal's (base at goal[3]), else 0. */
NPC_API int npc_touches_goal(const double *agent, const double *goal, double radius, double height,
                             int32_t *touches_out);

/* ---- Command selection (spec/c_abi.md, "Sampling") ------------------------------------------------
 * SplitMix64 words; u = (word >> 11) * 2^-53; the command is the first k whose running sum of the
 * probabilities (as doubles, in order) exceeds u times their sum. The Python runtime's
 * npc_sdk.runtime.sampling.CommandSampler gives the same commands from the same seed. */

typedef struct {
    uint64_t state;
} npc_sampler;

NPC_API int npc_sampler_seed(npc_sampler *sampler, uint64_t seed);
/* [out] *word_out: the next 64-bit word. */
NPC_API int npc_sampler_next(npc_sampler *sampler, uint64_t *word_out);
/* [out] *command_out: a command drawn from `count` in [1, 64] non-negative probabilities. */
NPC_API int npc_sample_command(npc_sampler *sampler, const float *probs, int32_t count, int32_t *command_out);
/* [out] *command_out: the most likely command (the first of equal ones), as argmax. */
NPC_API int npc_greedy_command(const float *probs, int32_t count, int32_t *command_out);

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

/* Sensing in the core (spec/level.md): a level file that `npc-sdk scene level` writes from a scene (its
   layered heightfield, the blocks the ray caster skips, and the ramps, stairs and outlines the support
   height reads), memory-mapped read-only: one level serves every group and thread. */
typedef struct npc_level npc_level; /* opaque */

/* Map the level file at path. NPC_ERR_IO when it cannot be read, NPC_ERR_RANGE when it is not a level
   file of this version or an array lies outside it (npc_last_error names the field). */
NPC_API int npc_level_load(const char *path, npc_level **out);
NPC_API int npc_level_destroy(npc_level *level);
/* The heightfield's grid: nx x ny cells of *cell_out metres from (0, 0). */
NPC_API int npc_level_size(const npc_level *level, int32_t *nx_out, int32_t *ny_out, double *cell_out);
/* The NPC_IMAGE_SIZE x NPC_IMAGE_SIZE object codes (row-major, row 0 up, column 0 left) seen from eye
   (x, y, z: the eyes, eye_height above the feet) looking level along yaw, as the reference sim casts
   them (spec/observation.md): the ground, goal (x, y, z, radius, height of the goal cylinder, or
   NULL), n_boxes boxes (7 doubles each: x0, y0, z0, x1, y1, z1, object code: props, other NPCs'
   bodies) and the level's spans, up to NPC_MAX_RANGE metres. */
NPC_API int npc_level_image(const npc_level *level, const double *eye, double yaw, const double *goal,
                            int32_t n_boxes, const double *boxes, uint8_t *codes_out);
/* The highest walkable top at or below z + step at (x, y): a span's top (a ramp's or stairs' true
   surface there), a flat solid's top whose outline holds (x, y), a box's top, or 0 (the ground). */
NPC_API int npc_level_support_height(const npc_level *level, double x, double y, double z, double step,
                                     int32_t n_boxes, const double *boxes, double *height_out);

/* A group senses in a level: it casts each deciding NPC's image and reads every NPC's support height
   itself, so the host gives positions only (npc_update_sensed). The level is borrowed: keep it loaded
   while the group is bound to it; NULL unbinds. The host's own rays (npc_update) stay supported. */
NPC_API int npc_group_set_level(npc_group *group, const npc_level *level);
/* This frame's dynamic boxes (props, doors, vehicles): n boxes of 7 doubles (x0, y0, z0, x1, y1, z1,
   object code), copied; they stay until the next call. The rays see them and the group's other NPCs
   (each a box of body_radius and body_height, coded obstacle); the support height stands on them. */
NPC_API int npc_set_boxes(npc_group *group, int32_t n, const double *boxes);

/* What the host's physics measured for one NPC this frame, when the core senses. */
typedef struct {
    double x, y;          /* planar position after the host's collisions (the feet's height is the controller's) */
    int32_t touch_wall;   /* 1 if the body touched a wall since the last frame */
    int32_t has_velocity; /* 1: vx, vy hold the planar velocity the host's collisions left */
    double vx, vy;
} npc_body;

/* npc_update with the sensors the core measures in the bound level: the support height at (x, y) for
   the controller's feet, and for each NPC deciding, its image from its eyes along its yaw with its goal
   (spec/observation.md). The same checks and outputs as npc_update. */
NPC_API int npc_update_sensed(npc_group *group, double dt, int32_t n, const int32_t *ids, const npc_body *bodies,
                              npc_output *outputs);

#ifdef __cplusplus
}
#endif
#endif
