/* The controller's internals, shared by npc_controller (one character) and the group (many
 * characters sharing one contract and one animation graph). Internal to libnpc_runtime. */
#ifndef NPC_CONTROLLER_H
#define NPC_CONTROLLER_H

#include "anim.h"
#include "check.h"
#include "json.h"
#include "npc_runtime.h"

#define CTL_NUM_COMMANDS 6
enum { P_TICK, P_WALK, P_TURN, P_GRAVITY, P_JUMP_H, P_JUMPF_H, P_JUMPF_SPEED, P_STEP, P_SNAP, P_RADIUS,
       P_HEIGHT, P_EYE, P_COUNT };

/* What every character of one contract shares. */
typedef struct {
    double params[P_COUNT];
    double jump_speed, jump_forward_up_speed;
    double actions[CTL_NUM_COMMANDS][4]; /* (fb, lr, ju, jf) of each command */
    anim_graph graph;
    int jump_event; /* id of "jump_impulse", -1 when the graph has none */
} ctl_model;

/* One character. */
typedef struct {
    const ctl_model *model;
    anim_player player;
    double x, y, z, yaw, vx, vy, vz, yaw_rate, time, accumulator;
    int grounded, accepted_command, ticks, event_count;
    int events[NPC_RT_MAX_EVENTS];
} ctl_state;

/* controller_params, commands and anim_graph of a parsed contract document. */
int ctl_model_load(checker *c, const json_value *doc, ctl_model *model);
void ctl_model_free(ctl_model *model);
/* New parameters (P_COUNT values, each finite and > 0, eye height <= body height): 0, or -1 with the
 * reason in `error`. */
int ctl_model_set_params(ctl_model *model, const double *params, char *error, size_t error_size);
/* The checked calls: arguments were validated by the caller. */
void ctl_reset(ctl_state *s, const ctl_model *model, double x, double y, double z, double yaw);
void ctl_step(ctl_state *s, int command, double support, double dt);
void ctl_fill(const ctl_state *s, npc_controller_state *out);
/* The library's version (npc_version). */
const char *runtime_version(void);

#endif
