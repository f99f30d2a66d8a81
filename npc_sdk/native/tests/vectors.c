/* Golden vector replay (spec/vectors/README.md) on the native core:  vectors DIR [WORK_DIR]
 * Replays DIR's controller.json, observation.json (linear and visual frames), route.json,
 * sampling.json and group.json (a hosted group fed the recorded probabilities, its model inputs
 * checked against the recorded ones), prints each mismatch, and ends with "N passed, N failed"
 * (one count per case: a controller case, a frame, a route update, a seed, a group frame). Exit 0
 * when nothing failed. WORK_DIR (default ".") receives the group's contract file. */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "json.h"
#include "npc_runtime.h"
#include "npc_sdk.h"

static int passed, failed, shown;
static double tol = 1e-9, tol32 = 1e-6;

static int mismatch(const char *where, const char *field, double want, double got) {
    if (shown++ < 40) printf("%s: %s is %.17g, expected %.17g\n", where, field, got, want);
    return 1;
}

static const json_value *get(const json_value *v, const char *key) {
    const json_value *m = json_get(v, key);
    if (!m) {
        fprintf(stderr, "vectors: missing key \"%s\"\n", key);
        exit(2);
    }
    return m;
}

static double num(const json_value *v, const char *key) { return get(v, key)->number; }
static int flag(const json_value *v, const char *key) { return get(v, key)->type == JSON_TRUE; }

static int near(const char *where, const char *field, double want, double got, double t) {
    if (fabs(want - got) <= t) return 0;
    return mismatch(where, field, want, got);
}

/* The pose and velocity of a recorded state or output against the core's. */
static int near_pose(const char *where, const json_value *w, double x, double y, double z, double yaw, double vx,
                     double vy, double vz) {
    int bad = 0;
    bad |= near(where, "x", num(w, "x"), x, tol);
    bad |= near(where, "y", num(w, "y"), y, tol);
    bad |= near(where, "z", num(w, "z"), z, tol);
    bad |= near(where, "yaw", num(w, "yaw"), yaw, tol);
    bad |= near(where, "vx", num(w, "vx"), vx, tol);
    bad |= near(where, "vy", num(w, "vy"), vy, tol);
    bad |= near(where, "vz", num(w, "vz"), vz, tol);
    return bad;
}

static int same_str(const char *where, const char *field, const json_value *want, const char *got) {
    if (want->type == JSON_NULL && got == NULL) return 0;
    if (want->type == JSON_STRING && got && strcmp(want->string, got) == 0) return 0;
    if (shown++ < 40)
        printf("%s: %s is %s, expected %s\n", where, field, got ? got : "null",
               want->type == JSON_STRING ? want->string : "null");
    return 1;
}

static void tally(int bad) {
    if (bad) failed++;
    else passed++;
}

static json_value load(const char *dir, const char *name) {
    char path[1024], error[256];
    size_t length;
    char *text;
    json_value doc;
    snprintf(path, sizeof path, "%s/%s", dir, name);
    if (!(text = json_read_file(path, &length))) {
        fprintf(stderr, "%s: cannot be read\n", path);
        exit(2);
    }
    if (json_parse(text, length, &doc, error, sizeof error)) {
        fprintf(stderr, "%s: %s\n", path, error);
        exit(2);
    }
    free(text);
    return doc;
}

static void image(const char *digits, uint8_t *out) {
    int k;
    for (k = 0; k < 900; k++) out[k] = (uint8_t)(digits[k] - '0');
}

/* ---- the controller ------------------------------------------------------------------------- */

static const char *state_name(const npc_controller *c, int kind, int index) {
    const char *name = NULL;
    if (kind == 0) npc_controller_state_name(c, index, &name);
    else if (kind == 1) npc_controller_clip(c, index, &name);
    else npc_controller_event_name(c, index, &name);
    return name;
}

static int compare_state(const char *where, const json_value *w, const npc_controller *c,
                         const npc_controller_state *s) {
    const json_value *events = get(w, "events");
    int bad = 0;
    size_t k;
    bad |= near(where, "time", num(w, "time"), s->time, tol);
    bad |= near_pose(where, w, s->x, s->y, s->z, s->yaw, s->vx, s->vy, s->vz);
    bad |= near(where, "yaw_rate", num(w, "yaw_rate"), s->yaw_rate, tol);
    bad |= near(where, "height", num(w, "height"), s->height, tol);
    bad |= near(where, "anim_time", num(w, "anim_time"), s->anim_time, tol);
    bad |= near(where, "blend_weight", num(w, "blend_weight"), s->blend_weight, tol);
    bad |= near(where, "grounded", flag(w, "grounded"), s->grounded, 0);
    bad |= near(where, "accepted_command", num(w, "accepted_command"), s->accepted_command, 0);
    bad |= near(where, "anim_state", num(w, "anim_state"), s->anim_state, 0);
    bad |= near(where, "ticks", num(w, "ticks"), s->ticks, 0);
    bad |= same_str(where, "anim_state_name", get(w, "anim_state_name"), state_name(c, 0, s->anim_state));
    bad |= same_str(where, "clip", get(w, "clip"), state_name(c, 1, s->anim_state));
    bad |= same_str(where, "previous_clip", get(w, "previous_clip"),
                    s->previous_state < 0 ? NULL : state_name(c, 1, s->previous_state));
    bad |= near(where, "event count", (double)events->count, s->event_count, 0);
    for (k = 0; k < events->count && k < NPC_RT_MAX_EVENTS && (int)k < s->event_count; k++)
        bad |= same_str(where, "event", &events->items[k], state_name(c, 2, s->events[k]));
    return bad;
}

static void controller(const char *dir) {
    json_value doc = load(dir, "controller.json");
    const json_value *contract = get(&doc, "contract"), *cases = get(&doc, "cases");
    char where[160];
    size_t i, k;
    for (i = 0; i < cases->count; i++) {
        const json_value *c = &cases->items[i], *ops = get(c, "ops");
        npc_controller *ctl = NULL;
        npc_controller_state s;
        int bad = 0;
        if (npc_controller_create(contract->string, strlen(contract->string), &ctl)) {
            printf("controller.json: the contract is refused: %s\n", npc_last_error());
            tally(1);
            continue;
        }
        for (k = 0; k < ops->count; k++) {
            const json_value *op = &ops->items[k], *a;
            snprintf(where, sizeof where, "controller.json case %zu op %zu", i, k);
            if ((a = json_get(op, "reset"))) {
                npc_controller_reset(ctl, a->items[0].number, a->items[1].number, a->items[2].number,
                                     a->items[3].number, &s);
                bad |= compare_state(where, get(op, "out"), ctl, &s);
            } else if ((a = json_get(op, "step"))) {
                if (npc_controller_step(ctl, (int)a->items[0].number, a->items[1].number, a->items[2].number, &s))
                    bad |= mismatch(where, "step refused", 0, 1);
                else
                    bad |= compare_state(where, get(op, "out"), ctl, &s);
            } else {
                double v[2];
                a = get(op, "sync");
                v[0] = a->items[2].number;
                v[1] = a->items[3].number;
                npc_controller_sync_planar(ctl, a->items[0].number, a->items[1].number,
                                           a->items[2].type == JSON_NULL ? NULL : v);
            }
        }
        npc_controller_destroy(ctl);
        tally(bad);
    }
    json_free(&doc);
}

/* ---- the observation and the route -------------------------------------------------------- */

static void observation(const char *dir, const npc_observation_spec *base) {
    json_value doc = load(dir, "observation.json");
    const json_value *frames = get(&doc, "linear_frames"), *visual = get(&doc, "visual_frames");
    char where[96];
    size_t i, k;
    for (i = 0; i < frames->count; i++) {
        const json_value *c = &frames->items[i], *p = get(c, "position"), *g = get(c, "goal"), *want = get(c, "linear");
        npc_observation_spec spec = *base;
        npc_linear_input in;
        float out[NPC_RT_MAX_LINEAR];
        int bad = 0;
        spec.animation_status = flag(c, "animation_status");
        spec.route = 0;
        spec.linear_size = spec.animation_status ? 19 : 17;
        in.x = p->items[0].number;
        in.y = p->items[1].number;
        in.z = p->items[2].number;
        in.goal_x = g->items[0].number;
        in.goal_y = g->items[1].number;
        in.goal_z = g->items[2].number;
        in.yaw = num(c, "yaw");
        in.reward = num(c, "reward");
        in.grounded = flag(c, "grounded");
        in.touch_wall = flag(c, "touch_wall");
        in.touch_goal = flag(c, "touch_goal");
        in.previous_command = (int)num(c, "previous_command");
        snprintf(where, sizeof where, "observation.json linear_frames[%zu]", i);
        if (npc_linear_frame(&spec, &in, out)) bad = mismatch(where, "refused", 0, 1);
        for (k = 0; !bad && k < want->count; k++) bad |= near(where, "value", want->items[k].number, out[k], tol32);
        tally(bad || (int)want->count != spec.linear_size);
    }
    for (i = 0; i < visual->count; i++) {
        const json_value *want = get(&visual->items[i], "visual");
        uint8_t codes[900];
        int32_t ints[900];
        int bad = 0;
        float out[900];
        image(get(&visual->items[i], "image")->string, codes);
        for (k = 0; k < 900; k++) ints[k] = codes[k];
        snprintf(where, sizeof where, "observation.json visual_frames[%zu]", i);
        npc_visual_frame(ints, out);
        for (k = 0; k < 900; k++) bad |= near(where, "value", want->items[k].number, out[k], tol32);
        tally(bad);
    }
    json_free(&doc);
}

static void vec3(const json_value *v, double *out) {
    out[0] = v->items[0].number;
    out[1] = v->items[1].number;
    out[2] = v->items[2].number;
}

static void route(const char *dir, const npc_observation_spec *base) {
    json_value doc = load(dir, "route.json");
    const json_value *params = get(&doc, "params"), *w = get(&doc, "waypoints"), *kinds = get(&doc, "kinds");
    const json_value *updates = get(&doc, "updates");
    npc_observation_spec spec = *base;
    npc_route *r = NULL;
    npc_route_tracker tracker;
    double *points = malloc(3 * w->count * sizeof(double));
    int32_t *codes = malloc(w->count * sizeof(int32_t));
    char where[64];
    size_t i, k;
    for (i = 0; i < w->count; i++) {
        vec3(&w->items[i], points + 3 * i);
        codes[i] = (int32_t)kinds->items[i].number;
    }
    spec.lookahead = num(params, "lookahead");
    spec.link_horizon = num(params, "link_horizon");
    spec.route_distance_scale = num(params, "distance_scale");
    spec.route_height_scale = num(params, "height_scale");
    spec.remaining_scale = num(params, "remaining_scale");
    spec.off_route_distance = num(params, "off_route_distance");
    spec.off_route_height = num(params, "off_route_height");
    spec.goal_horizon = num(params, "goal_horizon");
    if (npc_route_create((int32_t)w->count, points, codes, &r)) {
        printf("route.json: the route is refused: %s\n", npc_last_error());
        tally(1);
        return;
    }
    npc_route_tracker_reset(&tracker, r);
    for (i = 0; i < updates->count; i++) {
        const json_value *u = &updates->items[i], *fields = get(u, "route_fields");
        double p[3], t[3];
        npc_route_features f;
        float frame[NPC_RT_ROUTE_SIZE];
        int bad = 0;
        snprintf(where, sizeof where, "route.json update %zu", i);
        vec3(get(u, "position"), p);
        npc_route_tracker_update(&tracker, &spec, p[0], p[1], p[2], num(u, "elapsed"), &f);
        bad |= near(where, "segment", num(u, "segment"), f.segment, 0);
        bad |= near(where, "progress", num(u, "progress"), f.progress, tol);
        vec3(get(u, "target"), t);
        for (k = 0; k < 3; k++) bad |= near(where, "target", t[k], f.target[k], tol);
        bad |= near(where, "next_kind", num(u, "next_kind"), f.next_kind, 0);
        bad |= near(where, "next_distance", num(u, "next_distance"), f.next_distance, tol);
        vec3(get(u, "next_end"), t);
        for (k = 0; k < 3; k++) bad |= near(where, "next_end", t[k], f.next_end[k], tol);
        bad |= near(where, "remaining", num(u, "remaining"), f.remaining, tol);
        bad |= near(where, "off_route", flag(u, "off_route"), f.off_route, 0);
        bad |= near(where, "has_goal", get(u, "goal")->type != JSON_NULL, f.has_goal, 0);
        if (f.has_goal && get(u, "goal")->type != JSON_NULL) {
            vec3(get(u, "goal"), t);
            for (k = 0; k < 3; k++) bad |= near(where, "goal", t[k], f.goal[k], tol);
        }
        bad |= near(where, "blocked", flag(u, "blocked"), f.blocked, 0);
        if (f.blocked && get(u, "blocked_at")->type != JSON_NULL) {
            vec3(get(u, "blocked_at"), t);
            for (k = 0; k < 3; k++) bad |= near(where, "blocked_at", t[k], f.blocked_at[k], tol);
        }
        npc_route_frame(&spec, &f, p[0], p[1], p[2], num(u, "yaw"), frame);
        for (k = 0; k < fields->count; k++) bad |= near(where, "route field", fields->items[k].number, frame[k], tol32);
        tally(bad);
    }
    npc_route_destroy(r);
    free(points);
    free(codes);
    json_free(&doc);
}

/* ---- sampling ---------------------------------------------------------------------------------- */

static void sampling(const char *dir) {
    json_value doc = load(dir, "sampling.json");
    const json_value *words = get(&doc, "words"), *draws = get(&doc, "draws");
    npc_sampler s;
    size_t i, k;
    for (i = 0; i < words->count; i++) {
        const json_value *list = &words->items[i];
        int bad = 0;
        npc_sampler_seed(&s, strtoull(words->keys[i], NULL, 10));
        for (k = 0; k < list->count; k++) {
            uint64_t want = strtoull(list->items[k].string, NULL, 16), got = 0;
            npc_sampler_next(&s, &got);
            if (want != got) {
                if (shown++ < 40) printf("sampling.json seed %s word %zu: 0x%016" PRIX64 "\n", words->keys[i], k, got);
                bad = 1;
            }
        }
        tally(bad);
    }
    npc_sampler_seed(&s, (uint64_t)num(&doc, "seed"));
    for (i = 0; i < draws->count; i++) {
        const json_value *p = get(&draws->items[i], "probs");
        float probs[6];
        int32_t command = -1;
        for (k = 0; k < 6; k++) probs[k] = (float)p->items[k].number;
        npc_sample_command(&s, probs, 6, &command);
        tally(near("sampling.json draw", "command", num(&draws->items[i], "command"), command, 0));
    }
    json_free(&doc);
}

/* ---- the group --------------------------------------------------------------------------------- */

typedef struct {
    const json_value *decisions;
    size_t next;
    int t, f, bad;
} recorded;

static int policy(void *user, int32_t n, const float *visual, const float *linear, float *probs) {
    recorded *r = user;
    const json_value *d, *lin, *pr;
    int32_t i, k;
    (void)visual;
    if (r->next >= r->decisions->count) return 7;
    d = &r->decisions->items[r->next++];
    lin = get(d, "linear");
    pr = get(d, "probs");
    if ((size_t)n != pr->count) {
        r->bad |= mismatch("group.json decision", "rows", (double)pr->count, n);
        return 8;
    }
    for (i = 0; i < n; i++) {
        for (k = 0; k < r->t * r->f; k++)
            r->bad |= near("group.json decision", "linear input", lin->items[i].items[k].number,
                           linear[(size_t)i * (size_t)(r->t * r->f) + (size_t)k], tol32);
        for (k = 0; k < 6; k++) probs[6 * i + k] = (float)pr->items[i].items[k].number;
    }
    return 0;
}

static void group(const char *dir, const char *work, const char *contract, const npc_observation_spec *spec) {
    json_value doc = load(dir, "group.json");
    const json_value *npcs = get(&doc, "npcs"), *frames = get(&doc, "frames");
    char path[1024], where[96];
    recorded rec;
    npc_group *g = NULL;
    FILE *out;
    size_t i, k, n = npcs->count;
    int32_t *ids = calloc(n, sizeof *ids);
    npc_sensors *sensors = calloc(n, sizeof *sensors);
    npc_output *outs = calloc(n, sizeof *outs);
    uint8_t *images = calloc(n, 900);
    snprintf(path, sizeof path, "%s/npc_vectors_contract.json", work);
    if (!(out = fopen(path, "wb")) || fwrite(contract, 1, strlen(contract), out) != strlen(contract)) {
        fprintf(stderr, "%s: cannot be written\n", path);
        exit(2);
    }
    fclose(out);
    rec.decisions = get(&doc, "decisions");
    rec.next = 0;
    rec.t = spec->frame_stack;
    rec.f = spec->linear_size;
    rec.bad = 0;
    if (npc_group_create_hosted(path, policy, &rec, flag(&doc, "greedy"), (uint64_t)num(&doc, "seed"), &g)) {
        printf("group.json: %s\n", npc_last_error());
        tally(1);
        return;
    }
    for (i = 0; i < n; i++) {
        const json_value *c = &npcs->items[i], *r = get(c, "route"), *w = get(r, "waypoints"), *kinds = get(r, "kinds");
        double p[3], goal[3], *points = malloc(3 * w->count * sizeof(double));
        int32_t *codes = malloc(w->count * sizeof(int32_t));
        vec3(get(c, "position"), p);
        vec3(get(c, "goal"), goal);
        for (k = 0; k < w->count; k++) {
            vec3(&w->items[k], points + 3 * k);
            codes[k] = (int32_t)kinds->items[k].number;
        }
        if (npc_add_with_route(g, p[0], p[1], p[2], num(c, "yaw"), goal[0], goal[1], goal[2], (int32_t)w->count,
                               points, codes, &ids[i]))
            printf("group.json NPC %zu: %s\n", i, npc_last_error());
        free(points);
        free(codes);
    }
    for (i = 0; i < frames->count; i++) {
        const json_value *fr = &frames->items[i], *sn = get(fr, "sensors"), *want = get(fr, "outputs");
        int bad = 0;
        for (k = 0; k < n; k++) {
            const json_value *s = &sn->items[k], *v;
            double p[3];
            vec3(get(s, "position"), p);
            sensors[k].x = p[0];
            sensors[k].y = p[1];
            sensors[k].z = p[2];
            sensors[k].support_height = num(s, "support_height");
            sensors[k].touch_wall = flag(s, "touch_wall");
            sensors[k].has_velocity = (v = json_get(s, "velocity")) != NULL;
            sensors[k].vx = v ? v->items[0].number : 0.0;
            sensors[k].vy = v ? v->items[1].number : 0.0;
            if ((v = json_get(s, "visual"))) {
                image(v->string, images + 900 * k);
                sensors[k].visual = images + 900 * k;
            } else {
                sensors[k].visual = NULL;
            }
        }
        snprintf(where, sizeof where, "group.json frame %zu", i);
        rec.bad = 0;
        if (npc_update(g, num(fr, "dt"), (int32_t)n, ids, sensors, outs)) {
            printf("%s: %s\n", where, npc_last_error());
            tally(1);
            continue;
        }
        for (k = 0; k < n; k++) {
            const json_value *w = &want->items[k];
            const npc_output *o = &outs[k];
            bad |= near(where, "command", num(w, "command"), o->command, 0);
            bad |= near(where, "decided", flag(w, "decided"), o->decided, 0);
            bad |= near_pose(where, w, o->x, o->y, o->z, o->yaw, o->vx, o->vy, o->vz);
            bad |= near(where, "grounded", flag(w, "grounded"), o->grounded, 0);
            bad |= near(where, "anim_state", num(w, "anim_state"), o->anim_state, 0);
            bad |= near(where, "anim_time", num(w, "anim_time"), o->anim_time, tol);
            bad |= near(where, "reached_goal", flag(w, "reached_goal"), o->reached_goal, 0);
            bad |= near(where, "off_route", flag(w, "off_route"), o->off_route, 0);
            bad |= near(where, "route_progress", num(w, "route_progress"), o->route_progress, tol);
            bad |= near(where, "blocked", flag(w, "blocked"), o->blocked, 0);
        }
        tally(bad || rec.bad);
    }
    if (rec.next != rec.decisions->count) tally(mismatch("group.json", "model calls", (double)rec.decisions->count, (double)rec.next));
    npc_group_destroy(g);
    remove(path);
    free(ids);
    free(sensors);
    free(outs);
    free(images);
    json_free(&doc);
}

int main(int argc, char **argv) {
    const char *dir, *work;
    json_value gdoc;
    const json_value *contract;
    npc_observation_spec spec;
    if (argc < 2 || argc > 3) {
        fprintf(stderr, "usage: vectors DIR [WORK_DIR]\n");
        return 2;
    }
    dir = argv[1];
    work = argc == 3 ? argv[2] : ".";
    gdoc = load(dir, "group.json");
    contract = get(&gdoc, "contract");
    if (npc_observation_spec_load(contract->string, strlen(contract->string), &spec)) {
        printf("group.json: the contract is refused: %s\n", npc_last_error());
        return 1;
    }
    controller(dir);
    observation(dir, &spec);
    route(dir, &spec);
    sampling(dir);
    group(dir, work, contract->string, &spec);
    json_free(&gdoc);
    printf("%d passed, %d failed\n", passed, failed);
    return failed ? 1 : 0;
}
