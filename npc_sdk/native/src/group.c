/* The group: npc_sdk.h's two-level loop for many NPCs (npc_sdk/runtime/group.py, NpcGroup), on the
 * native core. Every input of a call is checked before any state moves, and a decision is built in
 * scratch buffers and committed only once the policy has answered: a failed call changes nothing.
 * After npc_group_create_hosted and npc_add, npc_update allocates nothing. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "group.h"
#include "observation.h"
#include "route.h"
#include "sampling.h"

#define PIXELS (NPC_RT_IMAGE_SIZE * NPC_RT_IMAGE_SIZE)
#define ERROR_SIZE 512

/* The live groups: a call with a handle that is not one of them (NULL, destroyed, or never made) is
 * refused instead of touching freed memory. */
static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
static npc_group **registry;
static size_t registry_count, registry_capacity;

static int registry_add(npc_group *g) {
    int rc = 0;
    pthread_mutex_lock(&registry_lock);
    if (registry_count == registry_capacity) {
        size_t cap = registry_capacity ? 2 * registry_capacity : 16;
        npc_group **p = realloc(registry, cap * sizeof *p);
        if (p) {
            registry = p;
            registry_capacity = cap;
        } else {
            rc = -1;
        }
    }
    if (rc == 0) registry[registry_count++] = g;
    pthread_mutex_unlock(&registry_lock);
    return rc;
}

/* 1 when `g` is live; with `drop`, it is also taken out of the registry. */
static int registry_has(const npc_group *g, int drop) {
    size_t k;
    int found = 0;
    pthread_mutex_lock(&registry_lock);
    for (k = 0; k < registry_count; k++) {
        if (registry[k] == g) {
            found = 1;
            if (drop) registry[k] = registry[--registry_count];
            break;
        }
    }
    pthread_mutex_unlock(&registry_lock);
    return found;
}

typedef struct {
    int32_t id;
    double goal[3];
    ctl_state ctl;
    npc_reward reward;
    int command, previous, touch_wall, started;
    double last_reward;
    npc_route *route;
    npc_route_tracker tracker;
    npc_route_features features;
    int has_features;
    double phase; /* where in the decision interval it decides (s) */
    double clock; /* its decision clock: it decides when this reaches the interval */
    double since; /* seconds since its last decision (the blocked timer) */
    int deciding; /* decides in the current call */
    /* a decision in the making */
    npc_reward next_reward;
    double next_last_reward;
    npc_route_tracker next_tracker;
    npc_route_features next_features;
} slot;

struct npc_group {
    ctl_model model;
    npc_observation_spec spec;
    double interval;
    npc_policy_fn policy;
    void *user;
    void (*release)(void *user);
    int greedy;
    npc_sampler sampler;
    slot *slots; /* row order */
    int count, capacity;
    int32_t next_id;
    int *index_of; /* id -> row, -1 for none; next_id entries */
    int id_capacity;
    unsigned *stamp; /* per row: the call that last named it (duplicate ids) */
    int *where;      /* per row: its index in the call's ids and sensors */
    int *rows;       /* the rows deciding in the current call, in row order */
    unsigned calls;
    float *visual, *linear;           /* the frame stacks: rows x T x 900, rows x T x F */
    float *next_visual, *next_linear; /* the decision's inputs, swapped in once it is committed */
    float *probs;                     /* rows x 6 */
    /* sensing in the core (npc_update_sensed) */
    const npc_level *level;     /* borrowed: outlives the group, or is unbound first */
    double *boxes;              /* the host's dynamic boxes this frame: 7 doubles each */
    int n_boxes, box_capacity;
    npc_sensors *sensed;        /* what the core measured for each NPC of the call */
    uint8_t *images;            /* their images, PIXELS each */
    double *seen;               /* the boxes one NPC's rays test: 7 doubles each */
    int sensed_capacity, seen_capacity, images_capacity;
};

#define fail npc_fail

const npc_observation_spec *group_spec(const npc_group *g) { return &g->spec; }

#define ok npc_ok

const char *npc_version(void) { return runtime_version(); }
const char *npc_contract_version(void) { return NPC_CONTRACT_VERSION; }

static void group_free(npc_group *g) {
    int i;
    if (!g) return;
    for (i = 0; i < g->count; i++) route_free(g->slots[i].route);
    if (g->release) g->release(g->user);
    ctl_model_free(&g->model);
    free(g->slots);
    free(g->index_of);
    free(g->stamp);
    free(g->where);
    free(g->rows);
    free(g->visual);
    free(g->linear);
    free(g->next_visual);
    free(g->next_linear);
    free(g->probs);
    free(g->boxes);
    free(g->sensed);
    free(g->images);
    free(g->seen);
    free(g);
}

int npc_group_create_hosted(const char *path, npc_policy_fn policy, void *user, int32_t greedy, uint64_t seed,
                            npc_group **out) {
    return group_create(path, policy, user, NULL, greedy, seed, out);
}

int group_create(const char *path, npc_policy_fn policy, void *user, void (*release)(void *), int32_t greedy,
                 uint64_t seed, npc_group **out) {
    char message[ERROR_SIZE];
    checker c;
    json_value doc;
    const json_value *model, *core, *interval;
    size_t length = 0;
    char *text;
    npc_group *g;
    if (!out) return fail(NPC_ERR_ARGUMENT, "npc_group_create_hosted: out is NULL");
    if (!path || !policy) return fail(NPC_ERR_ARGUMENT, "npc_group_create_hosted: NULL %s", path ? "policy" : "contract_path");
    if (!(text = json_read_file(path, &length))) return fail(NPC_ERR_IO, "%s: cannot be read", path);
    c.error = message;
    c.error_size = sizeof message;
    message[0] = '\0';
    if (json_parse(text, length, &doc, message, sizeof message)) {
        free(text);
        return fail(NPC_ERR_CONTRACT, "%s: %s", path, message);
    }
    free(text);
    if (!(g = calloc(1, sizeof *g))) {
        json_free(&doc);
        return fail(NPC_ERR_INTERNAL, "npc_group_create_hosted: out of memory");
    }
    if (ctl_model_load(&c, &doc, &g->model) || obs_spec_load(&c, &doc, &g->spec)) goto contract;
    interval = json_get(&doc, "decision_interval");
    if (check_number(&c, interval, "$.decision_interval", 0.0, 10.0, 1, &g->interval)) goto contract;
    model = json_get(&doc, "model");
    core = model ? json_get(model, "core") : NULL;
    if (!core || core->type != JSON_STRING) {
        check_fail(&c, "$.model.core", "missing", "\"ff\"");
        goto contract;
    }
    if (strcmp(core->string, "ff") != 0) {
        check_fail(&c, "$.model.core", "is a recurrent policy: a hosted group runs feed-forward policies", "\"ff\"");
        goto contract;
    }
    json_free(&doc);
    g->policy = policy;
    g->user = user;
    g->release = release;
    g->greedy = greedy != 0;
    g->sampler.state = seed;
    if (registry_add(g)) {
        group_free(g);
        return fail(NPC_ERR_INTERNAL, "npc_group_create: out of memory");
    }
    *out = g;
    return ok();
contract:
    json_free(&doc);
    group_free(g);
    return fail(NPC_ERR_CONTRACT, "%s: %s", path, message);
}

int npc_group_destroy(npc_group *g) {
    if (!g || !registry_has(g, 1))
        return fail(NPC_ERR_ARGUMENT, "npc_group_destroy: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    group_free(g);
    return ok();
}

static int finite3(double x, double y, double z) {
    return isfinite(x) && isfinite(y) && isfinite(z) && fabs(x) <= NPC_RT_MAX_COORDINATE && fabs(y) <= NPC_RT_MAX_COORDINATE &&
           fabs(z) <= NPC_RT_MAX_COORDINATE;
}

static int grow(npc_group *g) {
    int cap = g->capacity ? 2 * g->capacity : 8, t = g->spec.frame_stack, f = g->spec.linear_size;
    slot *slots = realloc(g->slots, (size_t)cap * sizeof *slots);
    unsigned *stamp;
    float *v[4];
    size_t sizes[4];
    int k;
    if (!slots) return -1;
    g->slots = slots;
    if (!(stamp = realloc(g->stamp, (size_t)cap * sizeof *stamp))) return -1;
    memset(stamp + g->capacity, 0, (size_t)(cap - g->capacity) * sizeof *stamp);
    g->stamp = stamp;
    {
        int *w = realloc(g->where, (size_t)cap * sizeof *w);
        if (!w) return -1;
        g->where = w;
        if (!(w = realloc(g->rows, (size_t)cap * sizeof *w))) return -1;
        g->rows = w;
    }
    sizes[0] = sizes[2] = (size_t)cap * (size_t)t * PIXELS;
    sizes[1] = sizes[3] = (size_t)cap * (size_t)t * (size_t)f;
    v[0] = g->visual;
    v[1] = g->linear;
    v[2] = g->next_visual;
    v[3] = g->next_linear;
    for (k = 0; k < 4; k++) {
        float *p = realloc(v[k], sizes[k] * sizeof(float));
        if (!p) return -1;
        v[k] = p;
        if (k == 0) g->visual = p;
        if (k == 1) g->linear = p;
        if (k == 2) g->next_visual = p;
        if (k == 3) g->next_linear = p;
    }
    {
        float *p = realloc(g->probs, (size_t)cap * 6 * sizeof(float));
        if (!p) return -1;
        g->probs = p;
    }
    g->capacity = cap;
    return 0;
}

static double dist3(const double *a, const double *b) {
    double dx = a[0] - b[0], dy = a[1] - b[1], dz = a[2] - b[2];
    return sqrt(dx * dx + dy * dy + dz * dz);
}

/* Begin a slot's episode from checked values (group._start). */
static int start(npc_group *g, slot *s, double x, double y, double z, double yaw, const double *goal) {
    if (g->spec.route) {
        double w[6];
        npc_route *r;
        w[0] = x;
        w[1] = y;
        w[2] = z;
        memcpy(w + 3, goal, 3 * sizeof(double));
        if (route_new(2, w, NULL, &r, NULL, 0)) return -1;
        route_free(s->route);
        s->route = r;
        route_tracker_reset(&s->tracker, r);
        s->has_features = 0;
    }
    ctl_reset(&s->ctl, &g->model, x, y, z, yaw);
    memcpy(s->goal, goal, 3 * sizeof(double));
    {
        double p[3];
        p[0] = x;
        p[1] = y;
        p[2] = z;
        npc_reward_reset(&s->reward, g->spec.alpha, dist3(p, goal));
    }
    s->command = s->previous = -1;
    s->last_reward = 0.0;
    s->touch_wall = s->started = 0;
    s->clock = s->since = 0.0;
    return 0;
}

/* group.default_phase: the golden-ratio sequence spreads NPC ids evenly over the interval. */
static double default_phase(int32_t id, double interval) { return interval * fmod((double)id * NPC_PHASE_STEP, 1.0); }

int npc_add(npc_group *g, double x, double y, double z, double yaw, double gx, double gy, double gz, int32_t *id_out) {
    double goal[3];
    slot *s;
    if (!g || !registry_has(g, 0))
        return fail(NPC_ERR_ARGUMENT, "npc_add: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!id_out) return fail(NPC_ERR_ARGUMENT, "npc_add: id_out is NULL");
    if (!finite3(x, y, z)) return fail(NPC_ERR_RANGE, "new NPC position is (%g, %g, %g), expected finite coordinates within 1e6 m", x, y, z);
    if (!finite3(gx, gy, gz)) return fail(NPC_ERR_RANGE, "new NPC goal is (%g, %g, %g), expected finite coordinates within 1e6 m", gx, gy, gz);
    if (!isfinite(yaw)) return fail(NPC_ERR_RANGE, "new NPC yaw is %g, expected a finite number", yaw);
    if (g->next_id == INT32_MAX) return fail(NPC_ERR_RANGE, "npc_add: no NPC ids left");
    if (g->count == g->capacity && grow(g)) return fail(NPC_ERR_INTERNAL, "npc_add: out of memory");
    if (g->next_id >= g->id_capacity) {
        int cap = g->id_capacity ? 2 * g->id_capacity : 16, k;
        int *p = realloc(g->index_of, (size_t)cap * sizeof *p);
        if (!p) return fail(NPC_ERR_INTERNAL, "npc_add: out of memory");
        for (k = g->id_capacity; k < cap; k++) p[k] = -1;
        g->index_of = p;
        g->id_capacity = cap;
    }
    s = &g->slots[g->count];
    memset(s, 0, sizeof *s);
    goal[0] = gx;
    goal[1] = gy;
    goal[2] = gz;
    if (start(g, s, x, y, z, yaw, goal)) return fail(NPC_ERR_INTERNAL, "npc_add: out of memory");
    s->id = g->next_id++;
    s->phase = default_phase(s->id, g->interval);
    g->index_of[s->id] = g->count++;
    *id_out = s->id;
    return ok();
}

static slot *find(npc_group *g, int32_t id) {
    if (id < 0 || id >= g->next_id || g->index_of[id] < 0) return NULL;
    return &g->slots[g->index_of[id]];
}

int npc_remove(npc_group *g, int32_t id) {
    slot *s;
    int row, last;
    size_t tv, tl;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_remove: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!(s = find(g, id))) return fail(NPC_ERR_ARGUMENT, "npc_remove: no NPC with id %d", (int)id);
    row = g->index_of[id];
    last = g->count - 1;
    route_free(s->route);
    if (row != last) { /* keep the rows packed: the last NPC takes the freed row */
        tv = (size_t)g->spec.frame_stack * PIXELS;
        tl = (size_t)g->spec.frame_stack * (size_t)g->spec.linear_size;
        g->slots[row] = g->slots[last];
        memcpy(g->visual + (size_t)row * tv, g->visual + (size_t)last * tv, tv * sizeof(float));
        memcpy(g->linear + (size_t)row * tl, g->linear + (size_t)last * tl, tl * sizeof(float));
        g->index_of[g->slots[row].id] = row;
        if (g->spec.route) g->slots[row].tracker.route = g->slots[row].route;
    }
    g->index_of[id] = -1;
    g->count--;
    return ok();
}

static int slot_due(const npc_group *g, const slot *s) { return !s->started || s->clock >= g->interval - 1e-9; }

static int due(const npc_group *g) {
    int i;
    for (i = 0; i < g->count; i++)
        if (slot_due(g, &g->slots[i])) return 1;
    return 0;
}

/* The slot of a per-NPC call `call`, or NULL with the calling thread's error set and its code in
   *code: an unknown handle, a NULL out-parameter (when `needs_out`), an unknown id. */
static slot *slot_arg(npc_group *g, int32_t id, int needs_out, const void *out, const char *call, int *code) {
    slot *s;
    *code = NPC_ERR_ARGUMENT;
    if (!g || !registry_has(g, 0)) {
        fail(NPC_ERR_ARGUMENT, "%s: unknown group handle (NULL, destroyed, or not from npc_group_create)", call);
        return NULL;
    }
    if (needs_out && !out) {
        fail(NPC_ERR_ARGUMENT, "%s: its out-parameter is NULL", call);
        return NULL;
    }
    if (!(s = find(g, id))) fail(NPC_ERR_ARGUMENT, "%s: no NPC with id %d", call, (int)id);
    return s;
}

int npc_deciding(npc_group *g, int32_t id, int32_t *due_out) {
    int code;
    slot *s = slot_arg(g, id, 1, due_out, "npc_deciding", &code);
    if (!s) return code;
    *due_out = slot_due(g, s);
    return ok();
}

int npc_set_phase(npc_group *g, int32_t id, double phase) {
    int code;
    slot *s = slot_arg(g, id, 0, NULL, "npc_set_phase", &code);
    if (!s) return code;
    if (!(isfinite(phase) && phase >= 0.0 && phase < g->interval))
        return fail(NPC_ERR_RANGE, "NPC %d phase is %g, expected seconds in [0, %g)", (int)id, phase, g->interval);
    if (s->started) s->clock += phase - s->phase;
    s->phase = phase;
    return ok();
}

int npc_phase(npc_group *g, int32_t id, double *phase_out) {
    int code;
    slot *s = slot_arg(g, id, 1, phase_out, "npc_phase", &code);
    if (!s) return code;
    *phase_out = s->phase;
    return ok();
}

int npc_decision_due(npc_group *g, int32_t *due_out) {
    if (!g || !registry_has(g, 0))
        return fail(NPC_ERR_ARGUMENT, "npc_decision_due: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!due_out) return fail(NPC_ERR_ARGUMENT, "npc_decision_due: due_out is NULL");
    *due_out = due(g);
    return ok();
}

static void copy_frames(float *dst, const float *src, int t, size_t size, int started) {
    /* the newest frame is in dst's last slot already; the older ones come from src, or repeat it */
    int k;
    for (k = 0; k < t - 1; k++)
        memcpy(dst + (size_t)k * size, started ? src + (size_t)(k + 1) * size : dst + (size_t)(t - 1) * size,
               size * sizeof(float));
}

/* Build the decision inputs of the `m` deciding rows (g->rows) into next_visual/next_linear, packed
   in that order, and the slots' next_* fields; each slot's blocked timer runs on its own `since`. */
static int build(npc_group *g, const npc_sensors *sensors, int m) {
    const npc_observation_spec *sp = &g->spec;
    int t = sp->frame_stack, f = sp->linear_size, paper = f - (sp->route ? NPC_RT_ROUTE_SIZE : 0), i, j, k;
    size_t tv = (size_t)t * PIXELS, tl = (size_t)t * (size_t)f;
    for (j = 0; j < m; j++) {
        slot *s = &g->slots[i = g->rows[j]];
        const npc_sensors *sn = &sensors[g->where[i]];
        float *v = g->next_visual + (size_t)j * tv, *l = g->next_linear + (size_t)j * tl;
        double elapsed = s->started ? s->since : 0.0;
        float *vnew = v + (size_t)(t - 1) * PIXELS, *lnew = l + (size_t)(t - 1) * (size_t)f;
        double pos[3];
        const double *goal;
        npc_linear_input in;
        int hit;
        pos[0] = sn->x;
        pos[1] = sn->y;
        pos[2] = s->ctl.z;
        for (k = 0; k < PIXELS; k++) vnew[k] = (float)sn->visual[k] / (float)(NPC_RT_NUM_CODES - 1);
        hit = touches_goal(pos, s->goal, g->model.params[P_RADIUS], g->model.params[P_HEIGHT]);
        s->next_reward = s->reward;
        s->next_last_reward = s->last_reward;
        if (s->started) npc_reward_step(&s->next_reward, dist3(pos, s->goal), hit, &s->next_last_reward);
        in.x = pos[0];
        in.y = pos[1];
        in.z = pos[2];
        if (sp->route) { /* the route goal past the goal horizon: the features come first */
            s->next_tracker = s->tracker;
            if (npc_route_tracker_update(&s->next_tracker, sp, pos[0], pos[1], pos[2], elapsed, &s->next_features)) return -1;
        }
        goal = sp->route && s->next_features.has_goal ? s->next_features.goal : s->goal;
        in.goal_x = goal[0];
        in.goal_y = goal[1];
        in.goal_z = goal[2];
        in.yaw = s->ctl.yaw;
        in.reward = s->next_last_reward;
        in.grounded = s->ctl.grounded;
        in.touch_wall = s->touch_wall || sn->touch_wall;
        in.touch_goal = hit;
        in.previous_command = s->previous;
        if (npc_linear_frame(sp, &in, lnew)) return -1;
        if (sp->route && npc_route_frame(sp, &s->next_features, pos[0], pos[1], pos[2], s->ctl.yaw, lnew + paper))
            return -1;
        copy_frames(v, g->visual + (size_t)i * tv, t, PIXELS, s->started);
        copy_frames(l, g->linear + (size_t)i * tl, t, (size_t)f, s->started);
    }
    return 0;
}

int npc_update(npc_group *g, double dt, int32_t n, const int32_t *ids, const npc_sensors *sensors,
               npc_output *outputs) {
    int i, j, k, m;
    unsigned call;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_update: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!(isfinite(dt) && dt > 0.0 && dt <= 1.0)) return fail(NPC_ERR_RANGE, "dt is %g, expected seconds in (0, 1]", dt);
    if (n != g->count) return fail(NPC_ERR_ARGUMENT, "npc_update: n is %d, the group has %d NPCs", (int)n, g->count);
    if (n > 0 && (!ids || !sensors || !outputs))
        return fail(NPC_ERR_ARGUMENT, "npc_update: NULL %s", !ids ? "ids" : (!sensors ? "sensors" : "outputs"));
    for (i = m = 0; i < g->count; i++)
        if ((g->slots[i].deciding = slot_due(g, &g->slots[i])) != 0) g->rows[m++] = i;
    if ((call = ++g->calls) == 0) { /* the stamps wrapped around: start them again */
        memset(g->stamp, 0, (size_t)g->capacity * sizeof *g->stamp);
        call = g->calls = 1;
    }
    /* Every input is checked before any state moves. */
    for (k = 0; k < n; k++) {
        const npc_sensors *sn = &sensors[k];
        int row;
        if (!find(g, ids[k])) return fail(NPC_ERR_ARGUMENT, "npc_update: no NPC with id %d", (int)ids[k]);
        row = g->index_of[ids[k]];
        if (g->stamp[row] == call) return fail(NPC_ERR_ARGUMENT, "npc_update: NPC %d is listed twice", (int)ids[k]);
        g->stamp[row] = call;
        g->where[row] = k;
        if (!finite3(sn->x, sn->y, sn->z))
            return fail(NPC_ERR_RANGE, "NPC %d position is (%g, %g, %g), expected finite coordinates within 1e6 m",
                        (int)ids[k], sn->x, sn->y, sn->z);
        if (!isfinite(sn->support_height) || fabs(sn->support_height) > NPC_RT_MAX_COORDINATE)
            return fail(NPC_ERR_RANGE, "NPC %d support_height is %g, expected a finite height within 1e6 m",
                        (int)ids[k], sn->support_height);
        if (sn->touch_wall != 0 && sn->touch_wall != 1)
            return fail(NPC_ERR_RANGE, "NPC %d touch_wall is %d, expected 0 or 1", (int)ids[k], (int)sn->touch_wall);
        if (sn->has_velocity != 0 && sn->has_velocity != 1)
            return fail(NPC_ERR_RANGE, "NPC %d has_velocity is %d, expected 0 or 1", (int)ids[k], (int)sn->has_velocity);
        if (sn->has_velocity && !(isfinite(sn->vx) && isfinite(sn->vy)))
            return fail(NPC_ERR_RANGE, "NPC %d velocity is (%g, %g), expected finite numbers", (int)ids[k], sn->vx, sn->vy);
        if (g->slots[row].deciding) {
            int p;
            if (!sn->visual)
                return fail(NPC_ERR_ARGUMENT, "NPC %d: this update decides, so sensors need its visual image",
                            (int)ids[k]);
            for (p = 0; p < PIXELS; p++)
                if (sn->visual[p] >= NPC_RT_NUM_CODES)
                    return fail(NPC_ERR_RANGE, "NPC %d visual holds code %d at pixel %d, expected 0..%d",
                                (int)ids[k], (int)sn->visual[p], p, NPC_RT_NUM_CODES - 1);
        }
    }
    if (m) {
        size_t tv = (size_t)g->spec.frame_stack * PIXELS, tl = (size_t)g->spec.frame_stack * (size_t)g->spec.linear_size;
        if (build(g, sensors, m)) return fail(NPC_ERR_INTERNAL, "npc_update: an observation could not be built");
        if ((k = g->policy(g->user, m, g->next_visual, g->next_linear, g->probs)) != 0)
            return fail(NPC_ERR_INTERNAL, "npc_update: the host's policy returned %d", k);
        for (k = 0; k < 6 * m; k++)
            if (!(g->probs[k] >= 0.0f) || !isfinite(g->probs[k]))
                return fail(NPC_ERR_RANGE, "npc_update: the host's policy gave NPC row %d probability %g",
                            g->rows[k / 6], (double)g->probs[k]);
        for (j = 0; j < m; j++) {
            double total = 0.0;
            for (k = 0; k < 6; k++) total += (double)g->probs[6 * j + k];
            if (!(total > 0.0))
                return fail(NPC_ERR_RANGE, "npc_update: the host's policy gave NPC row %d probabilities that sum to 0",
                            g->rows[j]);
        }
        /* commit: from here on nothing fails */
        for (j = 0; j < m; j++) {
            slot *s = &g->slots[i = g->rows[j]];
            const float *p = g->probs + 6 * j;
            int command = g->greedy ? greedy_command(p, 6) : sample_command(&g->sampler, p, 6);
            memcpy(g->visual + (size_t)i * tv, g->next_visual + (size_t)j * tv, tv * sizeof(float));
            memcpy(g->linear + (size_t)i * tl, g->next_linear + (size_t)j * tl, tl * sizeof(float));
            s->reward = s->next_reward;
            s->last_reward = s->next_last_reward;
            s->clock = s->started ? 0.0 : s->phase; /* a first decision starts the phase */
            s->since = 0.0;
            s->started = 1;
            s->touch_wall = 0;
            if (g->spec.route) {
                s->tracker = s->next_tracker;
                s->features = s->next_features;
                s->has_features = 1;
            }
            s->command = s->previous = command;
        }
    }
    for (i = 0; i < g->count; i++) /* the others hold a touch until their decision */
        if (!g->slots[i].deciding && sensors[g->where[i]].touch_wall) g->slots[i].touch_wall = 1;
    for (i = 0; i < g->count; i++) {
        slot *s = &g->slots[i];
        const npc_sensors *sn = &sensors[g->where[i]];
        npc_output *o = &outputs[g->where[i]];
        npc_controller_state st;
        double pos[3];
        s->ctl.x = sn->x; /* where the host's physics put the character */
        s->ctl.y = sn->y;
        if (sn->has_velocity) { /* and the planar velocity its collisions left */
            s->ctl.vx = sn->vx;
            s->ctl.vy = sn->vy;
        }
        ctl_step(&s->ctl, s->command, sn->support_height, dt);
        ctl_fill(&s->ctl, &st);
        pos[0] = s->ctl.x;
        pos[1] = s->ctl.y;
        pos[2] = s->ctl.z;
        o->id = s->id;
        o->command = s->command;
        o->decided = s->deciding;
        o->vx = s->ctl.vx;
        o->vy = s->ctl.vy;
        o->vz = s->ctl.vz;
        o->yaw = s->ctl.yaw;
        o->yaw_rate = s->ctl.yaw_rate;
        o->x = s->ctl.x;
        o->y = s->ctl.y;
        o->z = s->ctl.z;
        o->grounded = s->ctl.grounded;
        o->anim_state = s->ctl.player.state;
        o->anim_time = anim_player_normalized_time(&s->ctl.player);
        o->accepted_command = s->ctl.accepted_command;
        o->reached_goal = touches_goal(pos, s->goal, g->model.params[P_RADIUS], g->model.params[P_HEIGHT]);
        o->previous_state = st.previous_state;
        o->blend_weight = st.blend_weight;
        o->event_count = st.event_count;
        for (k = 0; k < NPC_MAX_EVENTS; k++) o->events[k] = k < NPC_RT_MAX_EVENTS ? st.events[k] : -1;
        o->off_route = s->has_features && s->features.off_route;
        o->blocked = s->has_features && s->features.blocked;
        o->route_progress = s->has_features ? s->features.progress : 0.0;
        for (k = 0; k < 3; k++) o->blocked_at[k] = o->blocked ? s->features.blocked_at[k] : 0.0;
    }
    for (i = 0; i < g->count; i++) {
        g->slots[i].clock += dt;
        g->slots[i].since += dt;
    }
    return ok();
}

/* A checked route for `who` (e.g. "NPC 3"): 0 and *out, or the failing code with the error set. */
static int make_route(npc_group *g, const char *call, const char *who, int32_t n, const double *waypoints,
                      const int32_t *kinds, npc_route **out) {
    char message[256];
    int rc;
    if (n < 2 || !waypoints)
        return fail(NPC_ERR_ARGUMENT, "%s: n is %d (expected >= 2) or waypoints is NULL", call, (int)n);
    if (n > NPC_RT_MAX_WAYPOINTS)
        return fail(NPC_ERR_RANGE, "%s: n is %d, expected at most %d waypoints", call, (int)n, NPC_RT_MAX_WAYPOINTS);
    if (!g->spec.route) return fail(NPC_ERR_CONTRACT, "%s: the policy is not route-guided; it takes no route", who);
    rc = route_new(n, waypoints, kinds, out, message, sizeof message);
    if (rc) return fail(rc == NPC_ERR_RANGE ? NPC_ERR_RANGE : NPC_ERR_INTERNAL, "%s: %s", call, message);
    return 0;
}

/* The slot follows route `r` from now on (it owns it); its flags clear until the next decision. */
static void install_route(slot *s, npc_route *r) {
    route_free(s->route);
    s->route = r;
    route_tracker_reset(&s->tracker, r);
    s->features.off_route = s->features.blocked = 0; /* answered: clear until the next decision */
    memset(s->features.blocked_at, 0, sizeof s->features.blocked_at);
}

int npc_set_route(npc_group *g, int32_t id, int32_t n, const double *waypoints, const int32_t *kinds) {
    char who[32];
    npc_route *r;
    slot *s;
    int rc;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_set_route: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!(s = find(g, id))) return fail(NPC_ERR_ARGUMENT, "npc_set_route: no NPC with id %d", (int)id);
    snprintf(who, sizeof who, "NPC %d", (int)id);
    if ((rc = make_route(g, "npc_set_route", who, n, waypoints, kinds, &r)) != 0) return rc;
    install_route(s, r);
    return ok();
}

int npc_add_with_route(npc_group *g, double x, double y, double z, double yaw, double gx, double gy, double gz,
                       int32_t n, const double *waypoints, const int32_t *kinds, int32_t *id_out) {
    npc_route *r;
    int rc;
    if (!g || !registry_has(g, 0))
        return fail(NPC_ERR_ARGUMENT, "npc_add_with_route: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if ((rc = make_route(g, "npc_add_with_route", "new NPC", n, waypoints, kinds, &r)) != 0) return rc;
    if ((rc = npc_add(g, x, y, z, yaw, gx, gy, gz, id_out)) != 0) {
        route_free(r);
        return rc;
    }
    install_route(find(g, *id_out), r);
    return ok();
}

int npc_reset(npc_group *g, int32_t id, double x, double y, double z, double yaw, double gx, double gy, double gz) {
    double goal[3];
    slot *s;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_reset: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!(s = find(g, id))) return fail(NPC_ERR_ARGUMENT, "npc_reset: no NPC with id %d", (int)id);
    if (!finite3(x, y, z)) return fail(NPC_ERR_RANGE, "NPC %d position is (%g, %g, %g), expected finite coordinates within 1e6 m", (int)id, x, y, z);
    if (!finite3(gx, gy, gz)) return fail(NPC_ERR_RANGE, "NPC %d goal is (%g, %g, %g), expected finite coordinates within 1e6 m", (int)id, gx, gy, gz);
    if (!isfinite(yaw)) return fail(NPC_ERR_RANGE, "NPC %d yaw is %g, expected a finite number", (int)id, yaw);
    goal[0] = gx;
    goal[1] = gy;
    goal[2] = gz;
    if (start(g, s, x, y, z, yaw, goal)) return fail(NPC_ERR_INTERNAL, "npc_reset: out of memory");
    return ok();
}

/* A name of the group's graph: kind 0 a state's name, 1 its clip, 2 an event's name. */
static int graph_name(npc_group *g, int32_t index, int kind, const char **name_out, const char *call) {
    const anim_graph *graph;
    int count;
    if (!g || !registry_has(g, 0))
        return fail(NPC_ERR_ARGUMENT, "%s: unknown group handle (NULL, destroyed, or not from npc_group_create)", call);
    if (!name_out) return fail(NPC_ERR_ARGUMENT, "%s: name_out is NULL", call);
    graph = &g->model.graph;
    count = kind == 2 ? graph->event_name_count : graph->state_count;
    if (index < 0 || index >= count)
        return fail(NPC_ERR_RANGE, "%s: %d is out of range, expected 0..%d", call, (int)index, count - 1);
    *name_out = kind == 2 ? graph->event_names[index] : (kind == 1 ? graph->states[index].clip : graph->states[index].name);
    return ok();
}

int npc_state_name(npc_group *g, int32_t state, const char **name_out) { return graph_name(g, state, 0, name_out, "npc_state_name"); }
int npc_clip_name(npc_group *g, int32_t state, const char **name_out) { return graph_name(g, state, 1, name_out, "npc_clip_name"); }
int npc_event_name(npc_group *g, int32_t event, const char **name_out) { return graph_name(g, event, 2, name_out, "npc_event_name"); }

int npc_route_status(npc_group *g, int32_t id, int32_t *off_route_out, double *progress_out) {
    slot *s;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_route_status: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!off_route_out || !progress_out)
        return fail(NPC_ERR_ARGUMENT, "npc_route_status: off_route_out and progress_out must not be NULL");
    if (!(s = find(g, id))) return fail(NPC_ERR_ARGUMENT, "npc_route_status: no NPC with id %d", (int)id);
    *off_route_out = s->has_features ? s->features.off_route : 0;
    *progress_out = s->has_features ? s->features.progress : 0.0;
    return ok();
}

int npc_route_blocked(npc_group *g, int32_t id, int32_t *blocked_out, double *where_out) {
    slot *s;
    int blocked;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_route_blocked: unknown group handle (NULL, destroyed, or not from npc_group_create)");
    if (!blocked_out || !where_out)
        return fail(NPC_ERR_ARGUMENT, "npc_route_blocked: blocked_out and where_out must not be NULL");
    if (!(s = find(g, id))) return fail(NPC_ERR_ARGUMENT, "npc_route_blocked: no NPC with id %d", (int)id);
    blocked = s->has_features && s->features.blocked;
    *blocked_out = blocked;
    memcpy(where_out, s->features.blocked_at, 3 * sizeof(double));
    if (!blocked) where_out[0] = where_out[1] = where_out[2] = 0.0;
    return ok();
}

/* ------------------------------------------------------------------------------------------------
 * Sensing in the core: a group bound to a level casts its NPCs' images and reads their support
 * heights itself; the host gives positions (and its dynamic boxes) only.
 * ------------------------------------------------------------------------------------------------ */

int npc_group_set_level(npc_group *g, const npc_level *level) {
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_group_set_level: unknown group handle");
    g->level = level;
    return ok();
}

static int reserve(void **p, int *capacity, int need, size_t size) {
    void *q;
    int cap = *capacity;
    if (need <= cap) return 0;
    while (cap < need) cap = cap ? 2 * cap : 16;
    if (!(q = realloc(*p, (size_t)cap * size))) return -1;
    *p = q;
    *capacity = cap;
    return 0;
}

int npc_set_boxes(npc_group *g, int32_t n, const double *boxes) {
    int32_t k;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_set_boxes: unknown group handle");
    if (n < 0 || (n > 0 && !boxes)) return fail(NPC_ERR_ARGUMENT, "npc_set_boxes: n is %d with %s boxes", (int)n, boxes ? "" : "NULL");
    for (k = 0; k < n; k++) {
        const double *b = boxes + 7 * k;
        int c, ok_box = b[3] >= b[0] && b[4] >= b[1] && b[5] >= b[2];
        for (c = 0; c < 7; c++) ok_box = ok_box && isfinite(b[c]) && fabs(b[c]) <= NPC_RT_MAX_COORDINATE;
        if (!ok_box)
            return fail(NPC_ERR_RANGE, "npc_set_boxes: box %d is (%g, %g, %g)..(%g, %g, %g), expected finite corners, "
                        "max >= min", (int)k, b[0], b[1], b[2], b[3], b[4], b[5]);
        if (!(b[6] >= 0 && b[6] < NPC_RT_NUM_CODES && b[6] == floor(b[6])))
            return fail(NPC_ERR_RANGE, "npc_set_boxes: box %d has code %g, expected 0..%d", (int)k, b[6], NPC_RT_NUM_CODES - 1);
    }
    if (reserve((void **)&g->boxes, &g->box_capacity, n, 7 * sizeof(double)))
        return fail(NPC_ERR_INTERNAL, "npc_set_boxes: out of memory");
    if (n) memcpy(g->boxes, boxes, (size_t)n * 7 * sizeof(double));
    g->n_boxes = n;
    return ok();
}

/* The boxes NPC row `self`'s rays from (ex, ey) may meet: the host's and the other NPCs' bodies
   (coded obstacle) within the sensor's range. Returns their count in g->seen, or -1. */
static int boxes_seen(npc_group *g, int self, const npc_body *bodies, double ex, double ey) {
    double r = g->model.params[P_RADIUS], h = g->model.params[P_HEIGHT];
    int k, n = 0, need = g->n_boxes + g->count;
    if (reserve((void **)&g->seen, &g->seen_capacity, need, 7 * sizeof(double))) return -1;
    for (k = 0; k < g->n_boxes; k++) {
        const double *b = g->boxes + 7 * k;
        double cx = 0.5 * (b[0] + b[3]) - ex, cy = 0.5 * (b[1] + b[4]) - ey;
        double half = 0.5 * hypot(b[3] - b[0], b[4] - b[1]);
        if (hypot(cx, cy) - half <= NPC_MAX_RANGE) memcpy(g->seen + 7 * n++, b, 7 * sizeof(double));
    }
    for (k = 0; k < g->count; k++) {
        const npc_body *o = &bodies[g->where[k]];
        double *b;
        if (k == self || hypot(o->x - ex, o->y - ey) - r * 1.5 > NPC_MAX_RANGE) continue;
        b = g->seen + 7 * n++;
        b[0] = o->x - r, b[1] = o->y - r, b[2] = g->slots[k].ctl.z;
        b[3] = o->x + r, b[4] = o->y + r, b[5] = g->slots[k].ctl.z + h, b[6] = NPC_CODE_OBSTACLE;
    }
    return n;
}

int npc_update_sensed(npc_group *g, double dt, int32_t n, const int32_t *ids, const npc_body *bodies,
                      npc_output *outputs) {
    int k, i;
    unsigned call;
    if (!g || !registry_has(g, 0)) return fail(NPC_ERR_ARGUMENT, "npc_update_sensed: unknown group handle");
    if (!g->level) return fail(NPC_ERR_ARGUMENT, "npc_update_sensed: the group senses in no level (npc_group_set_level)");
    if (n != g->count) return fail(NPC_ERR_ARGUMENT, "npc_update_sensed: n is %d, the group has %d NPCs", (int)n, g->count);
    if (n > 0 && (!ids || !bodies || !outputs))
        return fail(NPC_ERR_ARGUMENT, "npc_update_sensed: NULL %s", !ids ? "ids" : (!bodies ? "bodies" : "outputs"));
    if (reserve((void **)&g->sensed, &g->sensed_capacity, n, sizeof *g->sensed) ||
        reserve((void **)&g->images, &g->images_capacity, n, PIXELS)) /* grown, never reallocated per frame */
        return fail(NPC_ERR_INTERNAL, "npc_update_sensed: out of memory");
    if ((call = ++g->calls) == 0) {
        memset(g->stamp, 0, (size_t)g->capacity * sizeof *g->stamp);
        call = g->calls = 1;
    }
    for (k = 0; k < n; k++) { /* every id known and listed once; where[] maps rows to the call */
        int row;
        if (!find(g, ids[k])) return fail(NPC_ERR_ARGUMENT, "npc_update_sensed: no NPC with id %d", (int)ids[k]);
        row = g->index_of[ids[k]];
        if (g->stamp[row] == call) return fail(NPC_ERR_ARGUMENT, "npc_update_sensed: NPC %d is listed twice", (int)ids[k]);
        g->stamp[row] = call;
        g->where[row] = k;
        if (!finite3(bodies[k].x, bodies[k].y, 0.0))
            return fail(NPC_ERR_RANGE, "NPC %d position is (%g, %g), expected finite coordinates within 1e6 m",
                        (int)ids[k], bodies[k].x, bodies[k].y);
    }
    for (i = 0; i < g->count; i++) {
        const slot *s = &g->slots[i];
        const npc_body *b = &bodies[g->where[i]];
        npc_sensors *sn = &g->sensed[g->where[i]];
        int st;
        sn->x = b->x, sn->y = b->y, sn->z = s->ctl.z;
        sn->touch_wall = b->touch_wall, sn->has_velocity = b->has_velocity, sn->vx = b->vx, sn->vy = b->vy;
        sn->visual = NULL;
        st = npc_level_support_height(g->level, b->x, b->y, s->ctl.z, g->model.params[P_STEP], g->n_boxes, g->boxes,
                                      &sn->support_height);
        if (st != NPC_OK) return st;
        if (slot_due(g, s)) {
            uint8_t *img = g->images + (size_t)g->where[i] * PIXELS;
            double eye[3], goal[5];
            int seen = boxes_seen(g, i, bodies, b->x, b->y);
            if (seen < 0) return fail(NPC_ERR_INTERNAL, "npc_update_sensed: out of memory");
            eye[0] = b->x, eye[1] = b->y, eye[2] = s->ctl.z + g->model.params[P_EYE];
            goal[0] = s->goal[0], goal[1] = s->goal[1], goal[2] = s->goal[2];
            goal[3] = NPC_GOAL_RADIUS, goal[4] = NPC_GOAL_HEIGHT;
            st = npc_level_image(g->level, eye, s->ctl.yaw, goal, seen, g->seen, img);
            if (st != NPC_OK) return st;
            sn->visual = img;
        }
    }
    return npc_update(g, dt, n, ids, g->sensed, outputs);
}
