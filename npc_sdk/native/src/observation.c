/* The observation and the reward: the arithmetic of npc_sdk/runtime/observation.py and reward.py,
 * and the contract entries that set them. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "check.h"
#include "error.h"
#include "observation.h"
#include "json.h"
#include "npc_runtime.h"

/* contract.GOAL_REWARD, GOAL_RADIUS, GOAL_HEIGHT (tests hold them equal) */
#define GOAL_REWARD 100.0
#define GOAL_RADIUS 0.5
#define GOAL_HEIGHT 1.0
#define NUM_COMMANDS 6

typedef struct {
    const char *name;
    int size, animation_status, route;
} field;

/* contract.LINEAR_FIELDS then contract.ROUTE_FIELDS, in order */
static const field FIELDS[] = {
    {"goal_direction", 3, 0, 0}, {"goal_distance", 1, 0, 0}, {"forward", 3, 0, 0}, {"goal_alignment", 1, 0, 0},
    {"grounded", 1, 1, 0},       {"height", 1, 1, 0},        {"touch_wall", 1, 0, 0}, {"touch_goal", 1, 0, 0},
    {"previous_command", 6, 0, 0}, {"reward", 1, 0, 0},      {"route_direction", 3, 0, 1},
    {"route_distance", 1, 0, 1}, {"route_height", 1, 0, 1},  {"next_link", 5, 0, 1},
    {"next_link_distance", 1, 0, 1}, {"next_link_bearing", 2, 0, 1}, {"next_link_reach", 1, 0, 1},
    {"route_remaining", 1, 0, 1}, {"off_route", 1, 0, 1},
};

static const char *const ROUTE_KEYS[] = {"lookahead", "link_horizon", "distance_scale", "height_scale",
                                         "remaining_scale", "off_route_distance", "off_route_height", NULL};

static int check_layout(checker *c, const json_value *fields, const npc_observation_spec *spec) {
    static const char *const required[] = {"name", "offset", "size", NULL};
    static const char *const allowed[] = {"symbol", NULL};
    char at[CHECK_PATH], fp[CHECK_PATH];
    size_t k = 0, i;
    int offset = 0;
    double v;
    const char *name;
    if (check_array(c, fields, "$.observation.linear_fields", 1)) return -1;
    for (i = 0; i < sizeof FIELDS / sizeof FIELDS[0]; i++) {
        const field *f = &FIELDS[i];
        if ((f->animation_status && !spec->animation_status) || (f->route && !spec->route)) continue;
        path_index(at, "$.observation.linear_fields", k);
        if (k >= fields->count) return check_fail(c, at, "missing", f->name);
        if (check_object(c, &fields->items[k], at, required, allowed)) return -1;
        path_key(fp, at, "name");
        if (check_string(c, json_get(&fields->items[k], "name"), fp, &name)) return -1;
        if (strcmp(name, f->name) != 0) return check_fail(c, fp, "is another field than this runtime's", f->name);
        path_key(fp, at, "offset");
        if (check_number(c, json_get(&fields->items[k], "offset"), fp, offset, offset, 0, &v)) return -1;
        path_key(fp, at, "size");
        if (check_number(c, json_get(&fields->items[k], "size"), fp, f->size, f->size, 0, &v)) return -1;
        offset += f->size;
        k++;
    }
    if (k != fields->count) {
        path_index(at, "$.observation.linear_fields", k);
        return check_fail(c, at, "a field this runtime does not know", "no more fields");
    }
    if (offset != spec->linear_size)
        return check_fail(c, "$.observation.linear_size", "differs from the sum of the fields' sizes", NULL);
    return 0;
}

/* The object-code table: exactly this runtime's codes, in order (spec/observation.md). */
static int check_codes(checker *c, const json_value *codes) {
    static const char *const names[] = NPC_CODE_NAMES;
    char at[64];
    size_t k;
    const char *name;
    double code;
    if (check_array(c, codes, "$.object_codes", 1)) return -1;
    if (codes->count != NPC_NUM_CODES) {
        char why[64];
        snprintf(why, sizeof why, "has %d codes", (int)codes->count);
        return check_fail(c, "$.object_codes", why, "the 9 object codes 0..8 of spec/observation.md");
    }
    for (k = 0; k < codes->count; k++) {
        snprintf(at, sizeof at, "$.object_codes[%d].code", (int)k);
        if (check_number(c, json_get(&codes->items[k], "code"), at, (double)k, (double)k, 0, &code)) return -1;
        snprintf(at, sizeof at, "$.object_codes[%d].name", (int)k);
        if (check_string(c, json_get(&codes->items[k], "name"), at, &name)) return -1;
        if (strcmp(name, names[k]) != 0) return check_fail(c, at, "names another code", names[k]);
    }
    return 0;
}

int obs_spec_load(checker *cp, const json_value *doc, npc_observation_spec *out) {
    static const char *const obs_required[] = {"linear_size", "distance_scale", "height_scale", "reward_clip",
                                               "alpha", "linear_fields", NULL};
    static const char *const obs_allowed[] = {"route", "image_size", "field_of_view", "max_range", NULL};
    checker c = *cp; /* a copy of the caller's error buffer */
    npc_observation_spec s;
    const json_value *obs, *v;
    const char *version;
    double x;
    int major = -1, minor = -1;
    memset(&s, 0, sizeof s);
    if (doc->type != JSON_OBJECT) {
        check_fail(&c, "$", "is not an object", "the contract document (X.npc.json)");
        goto fail;
    }
    if (check_string(&c, json_get(doc, "contract_version"), "$.contract_version", &version)) goto fail;
    {
        int patch = -1, used = 0;
        if (strlen(version) > 32 || sscanf(version, "%d.%d.%d%n", &major, &minor, &patch, &used) != 3 ||
            used != (int)strlen(version) || major < 0 || minor < 0 || patch < 0) {
            check_fail(&c, "$.contract_version", "is not a version MAJOR.MINOR.PATCH", "1.x.y");
            goto fail;
        }
    }
    if (major != 1) {
        check_fail(&c, "$.contract_version", "is a major version this runtime does not read", "1.x.y");
        goto fail;
    }
    if (check_codes(&c, json_get(doc, "object_codes"))) goto fail;
    obs = json_get(doc, "observation");
    if (check_object(&c, obs, "$.observation", obs_required, obs_allowed)) goto fail;
    if (check_number(&c, json_get(doc, "frame_stack"), "$.frame_stack", 1, 64, 0, &x)) goto fail;
    s.frame_stack = (int)x;
    if (x != (double)s.frame_stack) {
        check_fail(&c, "$.frame_stack", "is not a whole number", "an integer in [1, 64]");
        goto fail;
    }
    if (check_bool(&c, json_get(doc, "animation_status"), "$.animation_status", &s.animation_status)) goto fail;
    s.route = 0;
    if ((v = json_get(obs, "route")) && check_bool(&c, v, "$.observation.route", &s.route)) goto fail;
    if (check_number(&c, json_get(obs, "linear_size"), "$.observation.linear_size", 1, NPC_RT_MAX_LINEAR, 0, &x))
        goto fail;
    s.linear_size = (int)x;
    if (check_number(&c, json_get(obs, "distance_scale"), "$.observation.distance_scale", 0, INFINITY, 1,
                     &s.distance_scale) ||
        check_number(&c, json_get(obs, "height_scale"), "$.observation.height_scale", 0, INFINITY, 1,
                     &s.height_scale) ||
        check_number(&c, json_get(obs, "reward_clip"), "$.observation.reward_clip", 0, INFINITY, 1,
                     &s.reward_clip) ||
        check_number(&c, json_get(obs, "alpha"), "$.observation.alpha", 0, INFINITY, 0, &s.alpha))
        goto fail;
    if (check_layout(&c, json_get(obs, "linear_fields"), &s)) goto fail;
    v = json_get(doc, "route");
    if (s.route) {
        static const char *const kinds[] = {"walk", "step_up", "jump_up", "drop", "gap_jump"};
        double *dst[] = {&s.lookahead, &s.route_distance_scale, &s.route_height_scale, &s.remaining_scale,
                         &s.off_route_distance, &s.off_route_height, &s.link_horizon};
        const char *keys[] = {"lookahead", "distance_scale", "height_scale", "remaining_scale",
                              "off_route_distance", "off_route_height", "link_horizon"};
        static const char *const allowed[] = {"link_kinds", "goal_horizon", NULL};
        const json_value *lk;
        char at[CHECK_PATH];
        int i;
        if (check_object(&c, v, "$.route", ROUTE_KEYS, allowed)) goto fail;
        for (i = 0; i < 7; i++) {
            path_key(at, "$.route", keys[i]);
            if (check_number(&c, json_get(v, keys[i]), at, 0, 1000, 1, dst[i])) goto fail;
        }
        s.goal_horizon = 0.0; /* contract 1.1: the goal itself */
        if (json_get(v, "goal_horizon") &&
            check_number(&c, json_get(v, "goal_horizon"), "$.route.goal_horizon", 0, 1000, 0, &s.goal_horizon))
            goto fail;
        if ((lk = json_get(v, "link_kinds"))) {
            if (check_array(&c, lk, "$.route.link_kinds", 1)) goto fail;
            if (lk->count != NPC_RT_NUM_LINK_KINDS) {
                check_fail(&c, "$.route.link_kinds", "does not list this runtime's 5 kinds",
                           "walk, step_up, jump_up, drop, gap_jump");
                goto fail;
            }
            for (i = 0; i < NPC_RT_NUM_LINK_KINDS; i++) {
                path_index(at, "$.route.link_kinds", (size_t)i);
                if (lk->items[i].type != JSON_STRING || strcmp(lk->items[i].string, kinds[i]) != 0) {
                    check_fail(&c, at, "is another link kind than this runtime's", kinds[i]);
                    goto fail;
                }
            }
        }
    } else if (v) {
        check_fail(&c, "$.route", "is given but observation.route is false", "no route entry");
        goto fail;
    }
    *out = s;
    return 0;
fail:
    return -1;
}

int npc_observation_spec_load(const char *text, size_t length, npc_observation_spec *out) {
    json_value doc;
    checker c;
    char message[256];
    int rc;
    if (!out || !text) return npc_fail(NPC_ERR_ARGUMENT, "npc_observation_spec_load: NULL %s", out ? "contract_json" : "spec_out");
    c.error = message;
    c.error_size = sizeof message;
    message[0] = '\0';
    if (json_parse(text, length, &doc, c.error, c.error_size)) return npc_fail(NPC_ERR_CONTRACT, "%s", message);
    rc = obs_spec_load(&c, &doc, out);
    json_free(&doc);
    return rc ? npc_fail(NPC_ERR_CONTRACT, "%s", message) : npc_ok();
}

int npc_linear_frame(const npc_observation_spec *spec, const npc_linear_input *in, float *f) {
    double dx, dy, dz, dist, fx, fy, r;
    int i, k;
    if (!spec || !in || !f) return npc_fail(NPC_ERR_ARGUMENT, "npc_linear_frame: a NULL argument");
    if (!isfinite(in->x) || !isfinite(in->y) || !isfinite(in->z) || !isfinite(in->goal_x) || !isfinite(in->goal_y) ||
        !isfinite(in->goal_z) || !isfinite(in->yaw) || !isfinite(in->reward))
        return npc_fail(NPC_ERR_RANGE, "npc_linear_frame: the pose, goal, yaw or reward is not finite");
    if (in->previous_command < -1 || in->previous_command >= NUM_COMMANDS)
        return npc_fail(NPC_ERR_RANGE, "npc_linear_frame: previous_command is %d, expected -1..5", (int)in->previous_command);
    dx = in->goal_x - in->x;
    dy = in->goal_y - in->y;
    dz = in->goal_z - in->z;
    dist = sqrt(dx * dx + dy * dy + dz * dz);
    if (dist > 0.0) {
        dx /= dist;
        dy /= dist;
        dz /= dist;
    } else {
        dx = dy = dz = 0.0;
    }
    fx = cos(in->yaw);
    fy = sin(in->yaw);
    f[0] = (float)dx;
    f[1] = (float)dy;
    f[2] = (float)dz;
    r = dist / spec->distance_scale;
    f[3] = (float)(r < 1.0 ? r : 1.0);
    f[4] = (float)fx;
    f[5] = (float)fy;
    f[6] = 0.0f;
    f[7] = (float)(fx * dx + fy * dy);
    i = 8;
    if (spec->animation_status) {
        f[8] = in->grounded ? 1.0f : 0.0f;
        r = in->z / spec->height_scale;
        f[9] = (float)(r < 0.0 ? 0.0 : (r > 1.0 ? 1.0 : r));
        i = 10;
    }
    f[i] = in->touch_wall ? 1.0f : 0.0f;
    f[i + 1] = in->touch_goal ? 1.0f : 0.0f;
    for (k = 0; k < NUM_COMMANDS; k++) f[i + 2 + k] = k == in->previous_command ? 1.0f : 0.0f;
    r = in->reward;
    f[i + 2 + NUM_COMMANDS] = (float)(r < -spec->reward_clip ? -spec->reward_clip : (r > spec->reward_clip ? spec->reward_clip : r));
    return npc_ok();
}

int npc_visual_frame(const int32_t *codes, float *out) {
    int k;
    if (!codes || !out) return npc_fail(NPC_ERR_ARGUMENT, "npc_visual_frame: a NULL argument");
    for (k = 0; k < NPC_RT_IMAGE_SIZE * NPC_RT_IMAGE_SIZE; k++)
        if (codes[k] < 0 || codes[k] >= NPC_RT_NUM_CODES)
            return npc_fail(NPC_ERR_RANGE, "npc_visual_frame: pixel %d holds code %d, expected 0..8", k, (int)codes[k]);
    for (k = 0; k < NPC_RT_IMAGE_SIZE * NPC_RT_IMAGE_SIZE; k++) out[k] = (float)codes[k] / (float)(NPC_RT_NUM_CODES - 1);
    return npc_ok();
}

int npc_reward_reset(npc_reward *rw, double alpha, double distance) {
    if (!rw) return npc_fail(NPC_ERR_ARGUMENT, "npc_reward_reset: reward is NULL");
    if (!(isfinite(alpha) && alpha >= 0.0) || !(isfinite(distance) && distance >= 0.0))
        return npc_fail(NPC_ERR_RANGE, "npc_reward_reset: alpha %g or distance %g is not a finite number >= 0", alpha, distance);
    rw->alpha = alpha;
    rw->best = distance;
    return npc_ok();
}

int npc_reward_step(npc_reward *rw, double distance, int32_t touched_goal, double *out) {
    double progress;
    if (!rw || !out) return npc_fail(NPC_ERR_ARGUMENT, "npc_reward_step: a NULL argument");
    if (!(isfinite(distance) && distance >= 0.0) || !isfinite(rw->best))
        return npc_fail(NPC_ERR_RANGE, "npc_reward_step: distance %g is not a finite number >= 0", distance);
    progress = rw->best - distance;
    if (progress < 0.0) progress = 0.0;
    if (distance < rw->best) rw->best = distance;
    *out = progress - rw->alpha + (touched_goal ? GOAL_REWARD : 0.0);
    return npc_ok();
}

int touches_goal(const double *a, const double *g, double radius, double height) {
    if (hypot(a[0] - g[0], a[1] - g[1]) > GOAL_RADIUS + radius) return 0;
    return a[2] <= g[2] + GOAL_HEIGHT && g[2] <= a[2] + height;
}

int npc_touches_goal(const double *a, const double *g, double radius, double height, int32_t *out) {
    if (!a || !g || !out) return npc_fail(NPC_ERR_ARGUMENT, "npc_touches_goal: a NULL argument");
    *out = touches_goal(a, g, radius, height);
    return npc_ok();
}
