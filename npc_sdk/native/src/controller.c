/* The character controller: the arithmetic of npc_sdk/runtime/controller.py, tick for tick. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "anim.h"
#include "check.h"
#include "json.h"
#include "npc_runtime.h"

#define NUM_COMMANDS 6
#define ERROR_SIZE 512
#define NPC_PI 3.14159265358979323846 /* math.pi */

static const char *const PARAM_NAMES[] = {"tick", "walk_speed", "turn_rate", "gravity", "jump_height",
                                          "jump_forward_height", "jump_forward_speed", "step_height",
                                          "ground_snap", "body_radius", "body_height", "eye_height", NULL};
enum { P_TICK, P_WALK, P_TURN, P_GRAVITY, P_JUMP_H, P_JUMPF_H, P_JUMPF_SPEED, P_STEP, P_SNAP, P_RADIUS,
       P_HEIGHT, P_EYE, P_COUNT };

static const char *const COMMAND_NAMES[NUM_COMMANDS] = {"forward", "backward", "turn_left", "turn_right", "jump",
                                                        "jump_forward"};

struct npc_controller {
    double params[P_COUNT];
    double jump_speed, jump_forward_up_speed;
    double actions[NUM_COMMANDS][4]; /* (fb, lr, ju, jf) of each command */
    anim_graph graph;
    anim_player player;
    int jump_event; /* id of "jump_impulse", -1 when the graph has none */
    double x, y, z, yaw, vx, vy, vz, yaw_rate, time, accumulator;
    int grounded, accepted_command, ticks, event_count;
    int events[NPC_RT_MAX_EVENTS];
    char error[ERROR_SIZE];
};

const char *npc_runtime_version(void) { return "0.1.0"; }

static double wrap(double a) {
    double r = fmod(a + NPC_PI, 2.0 * NPC_PI);
    if (r <= 0.0) r += 2.0 * NPC_PI;
    return r - NPC_PI;
}

static int load_params(checker *c, const json_value *v, double *params) {
    char at[CHECK_PATH];
    int i;
    if (check_object(c, v, "$.controller_params", PARAM_NAMES, NULL)) return -1;
    for (i = 0; i < P_COUNT; i++) {
        path_key(at, "$.controller_params", PARAM_NAMES[i]);
        if (check_number(c, json_get(v, PARAM_NAMES[i]), at, 0.0, INFINITY, 1, &params[i])) return -1;
    }
    if (params[P_EYE] > params[P_HEIGHT])
        return check_fail(c, "$.controller_params.eye_height", "is above the body height", "eye_height <= body_height");
    return 0;
}

static int load_commands(checker *c, const json_value *v, double actions[NUM_COMMANDS][4]) {
    static const char *const required[] = {"code", "name", "action_vector", NULL};
    char at[CHECK_PATH], fp[CHECK_PATH], ip[CHECK_PATH];
    const char *name;
    double code;
    int i, k;
    if (check_array(c, v, "$.commands", 1)) return -1;
    if (v->count != NUM_COMMANDS) return check_fail(c, "$.commands", "does not list 6 commands", "6 commands, codes 0-5");
    for (i = 0; i < NUM_COMMANDS; i++) {
        const json_value *item = &v->items[i], *vec;
        path_index(at, "$.commands", (size_t)i);
        if (check_object(c, item, at, required, NULL)) return -1;
        path_key(fp, at, "code");
        if (check_number(c, json_get(item, "code"), fp, (double)i, (double)i, 0, &code)) return -1;
        path_key(fp, at, "name");
        if (check_string(c, json_get(item, "name"), fp, &name)) return -1;
        if (strcmp(name, COMMAND_NAMES[i]) != 0) return check_fail(c, fp, "is not this code's command", COMMAND_NAMES[i]);
        path_key(fp, at, "action_vector");
        vec = json_get(item, "action_vector");
        if (check_array(c, vec, fp, 1)) return -1;
        if (vec->count != 4) return check_fail(c, fp, "does not hold 4 numbers", "(fb, lr, ju, jf)");
        for (k = 0; k < 4; k++) {
            path_index(ip, fp, (size_t)k);
            if (check_number(c, &vec->items[k], ip, -1.0, 1.0, 0, &actions[i][k])) return -1;
        }
    }
    return 0;
}

int npc_controller_create(const char *text, size_t length, npc_controller **out, char *error, size_t error_size) {
    json_value doc;
    checker c;
    npc_controller *ctl;
    char local[ERROR_SIZE];
    if (error && error_size) error[0] = '\0';
    if (!out || !text) {
        if (error && error_size) snprintf(error, error_size, "npc_controller_create: NULL %s", out ? "text" : "out");
        return NPC_RT_ERR_ARGUMENT;
    }
    *out = NULL;
    c.error = error ? error : local;
    c.error_size = error ? error_size : sizeof local;
    if (json_parse(text, length, &doc, c.error, c.error_size)) return NPC_RT_ERR_CONTRACT;
    ctl = calloc(1, sizeof *ctl);
    if (!ctl) {
        json_free(&doc);
        check_fail(&c, "$", "out of memory", NULL);
        return NPC_RT_ERR_INTERNAL;
    }
    if (doc.type != JSON_OBJECT) {
        check_fail(&c, "$", "is not an object", "the contract document (X.npc.json)");
        goto fail;
    }
    if (load_params(&c, json_get(&doc, "controller_params"), ctl->params)) goto fail;
    if (load_commands(&c, json_get(&doc, "commands"), ctl->actions)) goto fail;
    if (anim_graph_load(json_get(&doc, "anim_graph"), "$.anim_graph", &ctl->graph, c.error, c.error_size)) goto fail;
    json_free(&doc);
    ctl->jump_speed = sqrt(2.0 * ctl->params[P_GRAVITY] * ctl->params[P_JUMP_H]);
    ctl->jump_forward_up_speed = sqrt(2.0 * ctl->params[P_GRAVITY] * ctl->params[P_JUMPF_H]);
    ctl->jump_event = anim_graph_event_id(&ctl->graph, "jump_impulse");
    anim_player_reset(&ctl->player, &ctl->graph);
    npc_controller_reset(ctl, 0.0, 0.0, 0.0, 0.0, NULL);
    *out = ctl;
    return NPC_RT_OK;
fail:
    json_free(&doc);
    free(ctl);
    return NPC_RT_ERR_CONTRACT;
}

void npc_controller_destroy(npc_controller *ctl) {
    if (!ctl) return;
    anim_graph_free(&ctl->graph);
    free(ctl);
}

const char *npc_controller_error(const npc_controller *ctl) { return ctl ? ctl->error : "NULL controller"; }

static int refuse(npc_controller *ctl, int code, const char *what) {
    snprintf(ctl->error, sizeof ctl->error, "%s", what);
    return code;
}

int npc_controller_state_get(const npc_controller *ctl, npc_controller_state *s) {
    const anim_player *p;
    double w;
    int i;
    if (!ctl || !s) return NPC_RT_ERR_ARGUMENT;
    p = &ctl->player;
    s->time = ctl->time;
    s->x = ctl->x;
    s->y = ctl->y;
    s->z = ctl->z;
    s->yaw = ctl->yaw;
    s->vx = ctl->vx;
    s->vy = ctl->vy;
    s->vz = ctl->vz;
    s->yaw_rate = ctl->yaw_rate;
    s->height = ctl->z;
    s->anim_time = anim_player_normalized_time(p);
    w = anim_player_blend_weight(p);
    s->blend_weight = w;
    s->grounded = ctl->grounded;
    s->accepted_command = ctl->accepted_command;
    s->anim_state = p->state;
    s->previous_state = w < 1.0 ? p->previous : -1;
    s->ticks = ctl->ticks;
    s->event_count = ctl->event_count;
    for (i = 0; i < NPC_RT_MAX_EVENTS; i++) s->events[i] = i < ctl->event_count ? ctl->events[i] : -1;
    return NPC_RT_OK;
}

int npc_controller_reset(npc_controller *ctl, double x, double y, double z, double yaw, npc_controller_state *s) {
    if (!ctl) return NPC_RT_ERR_ARGUMENT;
    if (!isfinite(x) || !isfinite(y) || !isfinite(z) || !isfinite(yaw))
        return refuse(ctl, NPC_RT_ERR_RANGE, "npc_controller_reset: the pose is not finite");
    ctl->x = x;
    ctl->y = y;
    ctl->z = z;
    ctl->yaw = wrap(yaw);
    ctl->vx = ctl->vy = ctl->vz = ctl->yaw_rate = 0.0;
    ctl->grounded = 1;
    ctl->accepted_command = NPC_RT_NO_COMMAND;
    ctl->time = ctl->accumulator = 0.0;
    ctl->ticks = ctl->event_count = 0;
    anim_player_reset(&ctl->player, &ctl->graph);
    ctl->error[0] = '\0';
    return s ? npc_controller_state_get(ctl, s) : NPC_RT_OK;
}

int npc_controller_sync_planar(npc_controller *ctl, double x, double y, const double *velocity) {
    if (!ctl) return NPC_RT_ERR_ARGUMENT;
    if (!isfinite(x) || !isfinite(y))
        return refuse(ctl, NPC_RT_ERR_RANGE, "npc_controller_sync_planar: the position is not finite");
    if (velocity && (!isfinite(velocity[0]) || !isfinite(velocity[1])))
        return refuse(ctl, NPC_RT_ERR_RANGE, "npc_controller_sync_planar: the velocity is not finite");
    ctl->x = x;
    ctl->y = y;
    if (velocity) {
        ctl->vx = velocity[0];
        ctl->vy = velocity[1];
    }
    ctl->error[0] = '\0';
    return NPC_RT_OK;
}

static void tick(npc_controller *ctl, int command, double support, double h) {
    const double *p = ctl->params;
    anim_player *pl = &ctl->player;
    const double *a;
    double fx, fy, zero[4] = {0.0, 0.0, 0.0, 0.0};
    int jumped = 0, room = NPC_RT_MAX_EVENTS - ctl->event_count, fired;
    if (ctl->graph.states[pl->state].interruptible) ctl->accepted_command = command;
    fired = anim_player_update(pl, command, ctl->grounded, ctl->vz, h, ctl->events + (room > 0 ? ctl->event_count : 0),
                               room > 0 ? room : 0, ctl->jump_event, &jumped);
    ctl->event_count += fired;
    a = ctl->accepted_command >= 0 ? ctl->actions[ctl->accepted_command] : zero;
    fx = cos(ctl->yaw);
    fy = sin(ctl->yaw);
    if (jumped && ctl->grounded) {
        ctl->vz = a[2] * ctl->jump_speed + a[3] * ctl->jump_forward_up_speed;
        ctl->vx = a[3] * p[P_JUMPF_SPEED] * fx;
        ctl->vy = a[3] * p[P_JUMPF_SPEED] * fy;
        ctl->grounded = ctl->vz <= 0.0;
    }
    if (ctl->grounded) {
        double scale = ctl->graph.states[pl->state].locomotion;
        double speed = a[0] * p[P_WALK] * scale;
        ctl->vx = fx * speed;
        ctl->vy = fy * speed;
        ctl->yaw_rate = a[1] * p[P_TURN] * scale;
    } else {
        ctl->yaw_rate = 0.0;
    }
    ctl->yaw = wrap(ctl->yaw + ctl->yaw_rate * h);
    ctl->x += ctl->vx * h;
    ctl->y += ctl->vy * h;
    if (ctl->grounded) {
        if (support >= ctl->z - p[P_SNAP]) {
            ctl->z = support;
            ctl->vz = 0.0;
        } else {
            ctl->grounded = 0;
            ctl->vz = 0.0;
        }
    }
    if (!ctl->grounded) {
        double z = ctl->z + ctl->vz * h - 0.5 * p[P_GRAVITY] * h * h;
        double vz = ctl->vz - p[P_GRAVITY] * h;
        if (z <= support && vz <= 0.0) {
            ctl->z = support;
            ctl->vz = 0.0;
            ctl->grounded = 1;
            ctl->vx = ctl->vy = 0.0;
        } else {
            ctl->z = z > support ? z : support;
            ctl->vz = vz;
        }
    }
    ctl->time += h;
}

int npc_controller_step(npc_controller *ctl, int command, double support, double dt, npc_controller_state *s) {
    double h;
    if (!ctl) return NPC_RT_ERR_ARGUMENT;
    if (command < NPC_RT_NO_COMMAND || command >= NUM_COMMANDS)
        return refuse(ctl, NPC_RT_ERR_RANGE, "npc_controller_step: command out of range, expected -1..5");
    if (!isfinite(support))
        return refuse(ctl, NPC_RT_ERR_RANGE, "npc_controller_step: support_height is not finite");
    if (!(isfinite(dt) && dt > 0.0 && dt <= 1.0))
        return refuse(ctl, NPC_RT_ERR_RANGE, "npc_controller_step: dt outside (0, 1] s");
    h = ctl->params[P_TICK];
    ctl->accumulator += dt;
    ctl->ticks = ctl->event_count = 0;
    while (ctl->accumulator >= h - 1e-12) {
        ctl->accumulator -= h;
        tick(ctl, command, support, h);
        ctl->ticks++;
    }
    if (ctl->accumulator < 0.0) ctl->accumulator = 0.0;
    if (ctl->z < support) ctl->z = support;
    ctl->error[0] = '\0';
    return s ? npc_controller_state_get(ctl, s) : NPC_RT_OK;
}

int npc_controller_state_count(const npc_controller *ctl) { return ctl ? ctl->graph.state_count : 0; }

const char *npc_controller_state_name(const npc_controller *ctl, int state) {
    if (!ctl || state < 0 || state >= ctl->graph.state_count) return NULL;
    return ctl->graph.states[state].name;
}

const char *npc_controller_clip(const npc_controller *ctl, int state) {
    if (!ctl || state < 0 || state >= ctl->graph.state_count) return NULL;
    return ctl->graph.states[state].clip;
}

int npc_controller_event_count(const npc_controller *ctl) { return ctl ? ctl->graph.event_name_count : 0; }

const char *npc_controller_event_name(const npc_controller *ctl, int event) {
    if (!ctl || event < 0 || event >= ctl->graph.event_name_count) return NULL;
    return ctl->graph.event_names[event];
}
