/* The character controller: the arithmetic of npc_sdk/runtime/controller.py, tick for tick. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "error.h"

#define NUM_COMMANDS CTL_NUM_COMMANDS
#define ERROR_SIZE 512
#define NPC_PI 3.14159265358979323846 /* math.pi */

/* The parameters in the enum's order, each in (lo, hi]: ControllerParams' names and ranges, from the
   generated npc_contract.h. */
static const char *const PARAM_NAMES[P_COUNT + 1] = {NPC_PARAM_NAMES_LIST, NULL};
static const double PARAM_LO[P_COUNT] = NPC_PARAM_LO;
static const double PARAM_HI[P_COUNT] = NPC_PARAM_HI;

static const char *const COMMAND_NAMES[NUM_COMMANDS] = NPC_COMMAND_NAMES;

struct npc_controller {
    ctl_model model;
    ctl_state state;
};

const char *runtime_version(void) { return "0.1.0"; }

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
        if (check_number(c, json_get(v, PARAM_NAMES[i]), at, PARAM_LO[i], PARAM_HI[i], 1, &params[i])) return -1;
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

int ctl_model_load(checker *c, const json_value *doc, ctl_model *m) {
    memset(m, 0, sizeof *m);
    if (!doc || doc->type != JSON_OBJECT) return check_fail(c, "$", "is not an object", "the contract document (X.npc.json)");
    if (load_params(c, json_get(doc, "controller_params"), m->params)) return -1;
    if (load_commands(c, json_get(doc, "commands"), m->actions)) return -1;
    if (anim_graph_load(json_get(doc, "anim_graph"), "$.anim_graph", &m->graph, c->error, c->error_size)) return -1;
    m->jump_speed = sqrt(2.0 * m->params[P_GRAVITY] * m->params[P_JUMP_H]);
    m->jump_forward_up_speed = sqrt(2.0 * m->params[P_GRAVITY] * m->params[P_JUMPF_H]);
    m->jump_event = anim_graph_event_id(&m->graph, "jump_impulse");
    return 0;
}

int ctl_model_set_params(ctl_model *m, const double *params, char *error, size_t error_size) {
    int i;
    for (i = 0; i < P_COUNT; i++) {
        if (!isfinite(params[i]) || !(params[i] > PARAM_LO[i] && params[i] <= PARAM_HI[i])) {
            snprintf(error, error_size, "parameter %s is %g, expected a number in (%g, %g]", PARAM_NAMES[i], params[i],
                     PARAM_LO[i], PARAM_HI[i]);
            return -1;
        }
    }
    if (params[P_EYE] > params[P_HEIGHT]) {
        snprintf(error, error_size, "parameter eye_height is %g m, above the body height %g m", params[P_EYE],
                 params[P_HEIGHT]);
        return -1;
    }
    memcpy(m->params, params, sizeof m->params);
    m->jump_speed = sqrt(2.0 * m->params[P_GRAVITY] * m->params[P_JUMP_H]);
    m->jump_forward_up_speed = sqrt(2.0 * m->params[P_GRAVITY] * m->params[P_JUMPF_H]);
    return 0;
}

void ctl_model_free(ctl_model *m) {
    if (m) anim_graph_free(&m->graph);
}

void ctl_reset(ctl_state *s, const ctl_model *m, double x, double y, double z, double yaw) {
    s->model = m;
    s->x = x;
    s->y = y;
    s->z = z;
    s->yaw = wrap(yaw);
    s->vx = s->vy = s->vz = s->yaw_rate = 0.0;
    s->grounded = 1;
    s->accepted_command = NPC_RT_NO_COMMAND;
    s->time = s->accumulator = 0.0;
    s->ticks = s->event_count = 0;
    anim_player_reset(&s->player, &m->graph);
}

void ctl_fill(const ctl_state *c, npc_controller_state *s) {
    const anim_player *p = &c->player;
    double w = anim_player_blend_weight(p);
    int i;
    s->time = c->time;
    s->x = c->x;
    s->y = c->y;
    s->z = c->z;
    s->yaw = c->yaw;
    s->vx = c->vx;
    s->vy = c->vy;
    s->vz = c->vz;
    s->yaw_rate = c->yaw_rate;
    s->height = c->z;
    s->anim_time = anim_player_normalized_time(p);
    s->blend_weight = w;
    s->grounded = c->grounded;
    s->accepted_command = c->accepted_command;
    s->anim_state = p->state;
    s->previous_state = w < 1.0 ? p->previous : -1;
    s->ticks = c->ticks;
    s->event_count = c->event_count;
    for (i = 0; i < NPC_RT_MAX_EVENTS; i++) s->events[i] = i < c->event_count ? c->events[i] : -1;
}

static void tick(ctl_state *c, int command, double support, double h) {
    const ctl_model *m = c->model;
    const double *p = m->params;
    anim_player *pl = &c->player;
    static const double zero[4] = {0.0, 0.0, 0.0, 0.0};
    const double *a;
    double fx, fy;
    int jumped = 0, room = NPC_RT_MAX_EVENTS - c->event_count, fired;
    if (m->graph.states[pl->state].interruptible) c->accepted_command = command;
    fired = anim_player_update(pl, command, c->grounded, c->vz, h, c->events + (room > 0 ? c->event_count : 0),
                               room > 0 ? room : 0, m->jump_event, &jumped);
    c->event_count += fired;
    a = c->accepted_command >= 0 ? m->actions[c->accepted_command] : zero;
    fx = cos(c->yaw);
    fy = sin(c->yaw);
    if (jumped && c->grounded) {
        /* the take-off event of the animation (Fig. 7): effects of ju/jf start here */
        c->vz = a[2] * m->jump_speed + a[3] * m->jump_forward_up_speed;
        c->vx = a[3] * p[P_JUMPF_SPEED] * fx;
        c->vy = a[3] * p[P_JUMPF_SPEED] * fy;
        c->grounded = c->vz <= 0.0;
    }
    if (c->grounded) {
        /* Eq. 1, scaled by the animation state's locomotion */
        double scale = m->graph.states[pl->state].locomotion;
        double speed = a[0] * p[P_WALK] * scale;
        c->vx = fx * speed;
        c->vy = fy * speed;
        c->yaw_rate = a[1] * p[P_TURN] * scale;
    } else {
        c->yaw_rate = 0.0;
    }
    c->yaw = wrap(c->yaw + c->yaw_rate * h);
    c->x += c->vx * h;
    c->y += c->vy * h;
    if (c->grounded) {
        if (support >= c->z - p[P_SNAP]) {
            c->z = support;
            c->vz = 0.0;
        } else {
            c->grounded = 0; /* walked off an edge */
            c->vz = 0.0;
        }
    }
    if (!c->grounded) {
        double z = c->z + c->vz * h - 0.5 * p[P_GRAVITY] * h * h; /* exact under constant gravity */
        double vz = c->vz - p[P_GRAVITY] * h;
        if (z <= support && vz <= 0.0) {
            c->z = support;
            c->vz = 0.0;
            c->grounded = 1;
            c->vx = c->vy = 0.0;
        } else {
            c->z = z > support ? z : support;
            c->vz = vz;
        }
    }
    c->time += h;
}

void ctl_step(ctl_state *c, int command, double support, double dt) {
    double h = c->model->params[P_TICK];
    c->accumulator += dt;
    c->ticks = c->event_count = 0;
    while (c->accumulator >= h - 1e-12) {
        c->accumulator -= h;
        tick(c, command, support, h);
        c->ticks++;
    }
    if (c->accumulator < 0.0) c->accumulator = 0.0;
    if (c->z < support) c->z = support; /* a call too short for a tick still honours the floor */
}

/* ---- npc_controller: one character with its own contract ---- */

int npc_controller_create(const char *text, size_t length, npc_controller **out) {
    json_value doc;
    checker c;
    npc_controller *ctl;
    char message[ERROR_SIZE];
    if (!out || !text) return npc_fail(NPC_ERR_ARGUMENT, "npc_controller_create: NULL %s", out ? "contract_json" : "out");
    *out = NULL;
    message[0] = '\0';
    c.error = message;
    c.error_size = sizeof message;
    if (json_parse(text, length, &doc, c.error, c.error_size)) return npc_fail(NPC_ERR_CONTRACT, "%s", message);
    ctl = calloc(1, sizeof *ctl);
    if (!ctl) {
        json_free(&doc);
        return npc_fail(NPC_ERR_INTERNAL, "npc_controller_create: out of memory");
    }
    if (ctl_model_load(&c, &doc, &ctl->model)) {
        json_free(&doc);
        free(ctl);
        return npc_fail(NPC_ERR_CONTRACT, "%s", message);
    }
    json_free(&doc);
    ctl_reset(&ctl->state, &ctl->model, 0.0, 0.0, 0.0, 0.0);
    *out = ctl;
    return npc_ok();
}

int npc_controller_destroy(npc_controller *ctl) {
    if (ctl) {
        ctl_model_free(&ctl->model);
        free(ctl);
    }
    return npc_ok();
}

int npc_controller_state_get(const npc_controller *ctl, npc_controller_state *s) {
    if (!ctl || !s) return npc_fail(NPC_ERR_ARGUMENT, "npc_controller_state_get: a NULL argument");
    ctl_fill(&ctl->state, s);
    return npc_ok();
}

int npc_controller_reset(npc_controller *ctl, double x, double y, double z, double yaw, npc_controller_state *s) {
    if (!ctl) return npc_fail(NPC_ERR_ARGUMENT, "npc_controller_reset: controller is NULL");
    if (!isfinite(x) || !isfinite(y) || !isfinite(z) || !isfinite(yaw))
        return npc_fail(NPC_ERR_RANGE, "npc_controller_reset: the pose is not finite");
    ctl_reset(&ctl->state, &ctl->model, x, y, z, yaw);
    if (s) ctl_fill(&ctl->state, s);
    return npc_ok();
}

int npc_controller_sync_planar(npc_controller *ctl, double x, double y, const double *velocity) {
    if (!ctl) return npc_fail(NPC_ERR_ARGUMENT, "npc_controller_sync_planar: controller is NULL");
    if (!isfinite(x) || !isfinite(y))
        return npc_fail(NPC_ERR_RANGE, "npc_controller_sync_planar: the position is not finite");
    if (velocity && (!isfinite(velocity[0]) || !isfinite(velocity[1])))
        return npc_fail(NPC_ERR_RANGE, "npc_controller_sync_planar: the velocity is not finite");
    ctl->state.x = x;
    ctl->state.y = y;
    if (velocity) {
        ctl->state.vx = velocity[0];
        ctl->state.vy = velocity[1];
    }
    return npc_ok();
}

int npc_controller_step(npc_controller *ctl, int32_t command, double support, double dt, npc_controller_state *s) {
    if (!ctl) return npc_fail(NPC_ERR_ARGUMENT, "npc_controller_step: controller is NULL");
    if (command < NPC_RT_NO_COMMAND || command >= NUM_COMMANDS)
        return npc_fail(NPC_ERR_RANGE, "npc_controller_step: command is %d, expected -1..5", (int)command);
    if (!isfinite(support)) return npc_fail(NPC_ERR_RANGE, "npc_controller_step: support_height is not finite");
    if (!(isfinite(dt) && dt > 0.0 && dt <= 1.0))
        return npc_fail(NPC_ERR_RANGE, "npc_controller_step: dt is %g, outside (0, 1] s", dt);
    ctl_step(&ctl->state, command, support, dt);
    if (s) ctl_fill(&ctl->state, s);
    return npc_ok();
}

/* A count or a name of the graph (kind 0 states, 1 clips, 2 events). */
static int graph_query(const npc_controller *ctl, int kind, int32_t index, const char **name_out, int32_t *count_out,
                       const char *call) {
    const anim_graph *g;
    int count;
    if (!ctl || (!name_out && !count_out)) return npc_fail(NPC_ERR_ARGUMENT, "%s: a NULL argument", call);
    g = &ctl->model.graph;
    count = kind == 2 ? g->event_name_count : g->state_count;
    if (count_out) {
        *count_out = count;
        return npc_ok();
    }
    if (index < 0 || index >= count)
        return npc_fail(NPC_ERR_RANGE, "%s: %d is out of range, expected 0..%d", call, (int)index, count - 1);
    *name_out = kind == 2 ? g->event_names[index] : (kind == 1 ? g->states[index].clip : g->states[index].name);
    return npc_ok();
}

int npc_controller_state_count(const npc_controller *ctl, int32_t *count_out) {
    return graph_query(ctl, 0, 0, NULL, count_out, "npc_controller_state_count");
}
int npc_controller_state_name(const npc_controller *ctl, int32_t state, const char **name_out) {
    return graph_query(ctl, 0, state, name_out, NULL, "npc_controller_state_name");
}
int npc_controller_clip(const npc_controller *ctl, int32_t state, const char **name_out) {
    return graph_query(ctl, 1, state, name_out, NULL, "npc_controller_clip");
}
int npc_controller_event_count(const npc_controller *ctl, int32_t *count_out) {
    return graph_query(ctl, 2, 0, NULL, count_out, "npc_controller_event_count");
}
int npc_controller_event_name(const npc_controller *ctl, int32_t event, const char **name_out) {
    return graph_query(ctl, 2, event, name_out, NULL, "npc_controller_event_name");
}
