/* The animation graph and its player: the arithmetic of npc_sdk/anim_graph/player.py, the checks of
 * npc_sdk/anim_graph/document.py (same JSON paths in the messages). */
#include "anim.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"

static const char *const COMMAND_NAMES[] = {"none", "forward", "backward", "turn_left", "turn_right",
                                             "jump", "jump_forward"}; /* codes -1..5 */

static char *dup_string(const char *s) {
    size_t n = strlen(s) + 1;
    char *d = malloc(n);
    if (d) memcpy(d, s, n);
    return d;
}

static int state_ref(checker *c, const anim_graph *g, const json_value *v, const char *path, int *out) {
    const char *name;
    int i;
    if (check_string(c, v, path, &name)) return -1;
    for (i = 0; i < g->state_count; i++) {
        if (strcmp(g->states[i].name, name) == 0) {
            *out = i;
            return 0;
        }
    }
    return check_fail(c, path, "names an unknown state", "the name of one of $.states");
}

static int event_name_id(anim_graph *g, const char *name) {
    int i;
    char *copy;
    for (i = 0; i < g->event_name_count; i++)
        if (strcmp(g->event_names[i], name) == 0) return i;
    copy = dup_string(name);
    if (!copy) return -1;
    g->event_names[g->event_name_count] = copy;
    return g->event_name_count++;
}

static int load_state(checker *c, anim_graph *g, const json_value *raw, const char *path, int index) {
    static const char *const required[] = {"name", "clip", "duration", NULL};
    static const char *const allowed[] = {"loop", "locomotion", "interruptible", "events", "description", NULL};
    char at[CHECK_PATH], ep[CHECK_PATH], fp[CHECK_PATH];
    anim_state *s = &g->states[index];
    const json_value *v, *events;
    const char *text;
    size_t k;
    int i, j;
    if (check_object(c, raw, path, required, allowed)) return -1;
    if ((v = json_get(raw, "description"))) {
        path_key(at, path, "description");
        if (check_string(c, v, at, &text)) return -1;
    }
    path_key(at, path, "name");
    if (check_string(c, json_get(raw, "name"), at, &text)) return -1;
    for (i = 0; i < index; i++) {
        if (strcmp(g->states[i].name, text) == 0) {
            char why[CHECK_PATH + 32];
            snprintf(why, sizeof why, "duplicate state name (also $.states[%d])", i);
            return check_fail(c, at, why, "unique state names");
        }
    }
    if (!(s->name = dup_string(text))) return check_fail(c, path, "out of memory", NULL);
    path_key(at, path, "clip");
    if (check_string(c, json_get(raw, "clip"), at, &text)) return -1;
    if (!(s->clip = dup_string(text))) return check_fail(c, path, "out of memory", NULL);
    path_key(at, path, "duration");
    if (check_number(c, json_get(raw, "duration"), at, 0.0, INFINITY, 1, &s->duration)) return -1;
    s->loop = 0;
    s->locomotion = 1.0;
    s->interruptible = 1;
    if ((v = json_get(raw, "loop"))) {
        path_key(at, path, "loop");
        if (check_bool(c, v, at, &s->loop)) return -1;
    }
    if ((v = json_get(raw, "locomotion"))) {
        path_key(at, path, "locomotion");
        if (check_number(c, v, at, 0.0, 2.0, 0, &s->locomotion)) return -1;
    }
    if ((v = json_get(raw, "interruptible"))) {
        path_key(at, path, "interruptible");
        if (check_bool(c, v, at, &s->interruptible)) return -1;
    }
    s->first_event = g->event_total;
    s->event_count = 0;
    if ((events = json_get(raw, "events"))) {
        static const char *const ev_required[] = {"name", "time", NULL};
        path_key(at, path, "events");
        if (check_array(c, events, at, 0)) return -1;
        for (k = 0; k < events->count; k++) {
            anim_event e;
            path_index(ep, at, k);
            if (check_object(c, &events->items[k], ep, ev_required, NULL)) return -1;
            path_key(fp, ep, "name");
            if (check_string(c, json_get(&events->items[k], "name"), fp, &text)) return -1;
            path_key(fp, ep, "time");
            if (check_number(c, json_get(&events->items[k], "time"), fp, 0.0, 1.0, 0, &e.time)) return -1;
            if ((e.name = event_name_id(g, text)) < 0) return check_fail(c, fp, "out of memory", NULL);
            /* insertion keeps equal times in document order, as Python's stable sort */
            j = s->event_count;
            while (j > 0 && g->events[s->first_event + j - 1].time > e.time) {
                g->events[s->first_event + j] = g->events[s->first_event + j - 1];
                j--;
            }
            g->events[s->first_event + j] = e;
            s->event_count++;
            g->event_total++;
        }
        if (s->event_count && s->duration < ANIM_MIN_EVENT_DURATION) {
            path_key(fp, path, "duration");
            return check_fail(c, fp, "too short for a state with events", "at least 0.001 s");
        }
        if (s->loop && s->event_count > ANIM_MAX_LOOP_EVENTS)
            return check_fail(c, at, "a looping state with more than 64 events", "at most 64");
    }
    return 0;
}

static int load_condition(checker *c, const json_value *raw, const char *path, anim_transition *t) {
    static const char *const allowed[] = {"command", "grounded", "vz_sign", "min_time", "finished", NULL};
    char at[CHECK_PATH], ip[CHECK_PATH];
    const json_value *v;
    const char *text;
    size_t k;
    int code, flag;
    t->has_commands = 0;
    t->commands = 0;
    t->grounded = -1;
    t->vz_sign = -2;
    t->min_time = 0.0;
    t->finished = -1;
    if (!raw) return 0;
    if (check_object(c, raw, path, NULL, allowed)) return -1;
    if ((v = json_get(raw, "command"))) {
        path_key(at, path, "command");
        if (check_array(c, v, at, 1)) return -1;
        for (k = 0; k < v->count; k++) {
            path_index(ip, at, k);
            if (check_string(c, &v->items[k], ip, &text)) return -1;
            for (code = 0; code < 7; code++)
                if (strcmp(COMMAND_NAMES[code], text) == 0) break;
            if (code == 7)
                return check_fail(c, ip, "unknown command",
                                  "one of none, forward, backward, turn_left, turn_right, jump, jump_forward");
            if (t->commands & (1u << code)) return check_fail(c, ip, "command listed twice", NULL);
            t->commands |= 1u << code;
        }
        t->has_commands = 1;
    }
    if ((v = json_get(raw, "grounded"))) {
        path_key(at, path, "grounded");
        if (check_bool(c, v, at, &flag)) return -1;
        t->grounded = flag;
    }
    if ((v = json_get(raw, "vz_sign"))) {
        path_key(at, path, "vz_sign");
        if (v->type != JSON_STRING) return check_fail(c, at, "is not a string", "\"negative\", \"zero\" or \"positive\"");
        if (strcmp(v->string, "negative") == 0) t->vz_sign = -1;
        else if (strcmp(v->string, "zero") == 0) t->vz_sign = 0;
        else if (strcmp(v->string, "positive") == 0) t->vz_sign = 1;
        else return check_fail(c, at, "is an unknown sign", "\"negative\", \"zero\" or \"positive\"");
    }
    if ((v = json_get(raw, "min_time"))) {
        path_key(at, path, "min_time");
        if (check_number(c, v, at, 0.0, INFINITY, 0, &t->min_time)) return -1;
    }
    if ((v = json_get(raw, "finished"))) {
        path_key(at, path, "finished");
        if (check_bool(c, v, at, &flag)) return -1;
        t->finished = flag;
    }
    return 0;
}

/* sources: a bitmap of state_count bytes (all 1 for "*") */
static int load_transition(checker *c, anim_graph *g, const json_value *raw, const char *path, anim_transition *t,
                           unsigned char *sources, int *any) {
    static const char *const required[] = {"from", "to", NULL};
    static const char *const allowed[] = {"conditions", "blend", "description", NULL};
    char at[CHECK_PATH], ip[CHECK_PATH];
    const json_value *from, *v;
    const char *text;
    size_t k;
    int s, count = 0, only = -1;
    if (check_object(c, raw, path, required, allowed)) return -1;
    if ((v = json_get(raw, "description"))) {
        path_key(at, path, "description");
        if (check_string(c, v, at, &text)) return -1;
    }
    memset(sources, 0, (size_t)g->state_count);
    from = json_get(raw, "from");
    path_key(at, path, "from");
    *any = from->type == JSON_STRING && strcmp(from->string, "*") == 0;
    if (*any) {
        memset(sources, 1, (size_t)g->state_count);
    } else if (from->type == JSON_ARRAY) {
        if (check_array(c, from, at, 1)) return -1;
        for (k = 0; k < from->count; k++) {
            path_index(ip, at, k);
            if (state_ref(c, g, &from->items[k], ip, &s)) return -1;
            count += !sources[s];
            sources[s] = 1;
            only = s;
        }
    } else {
        if (state_ref(c, g, from, at, &s)) return -1;
        sources[s] = 1;
        count = 1;
        only = s;
    }
    path_key(at, path, "to");
    v = json_get(raw, "to");
    if (v->type == JSON_STRING && strcmp(v->string, "*") == 0)
        return check_fail(c, at, "\"*\" is only allowed in \"from\"", "a state name");
    if (state_ref(c, g, v, at, &t->target)) return -1;
    if (!*any && count == 1 && only == t->target)
        return check_fail(c, at, "a transition from a state to itself never fires", "another state");
    path_key(at, path, "conditions");
    if (load_condition(c, json_get(raw, "conditions"), at, t)) return -1;
    t->blend = 0.0;
    if ((v = json_get(raw, "blend"))) {
        path_key(at, path, "blend");
        if (check_number(c, v, at, 0.0, INFINITY, 0, &t->blend)) return -1;
    }
    return 0;
}

int anim_graph_load(const json_value *doc, const char *path, anim_graph *g, char *error, size_t error_size) {
    static const char *const required[] = {"format", "version", "name", "initial", "states", "transitions", NULL};
    static const char *const allowed[] = {"description", NULL};
    checker c;
    char at[CHECK_PATH], ip[CHECK_PATH];
    const json_value *states, *transitions, *v;
    const char *text;
    unsigned char *sources = NULL;
    int i, j, n, total_events = 0, any;
    double version;
    size_t k;
    c.error = error;
    c.error_size = error_size;
    memset(g, 0, sizeof *g);
    if (check_object(&c, doc, path, required, allowed)) return -1;
    path_key(at, path, "format");
    if (check_string(&c, json_get(doc, "format"), at, &text)) return -1;
    if (strcmp(text, "npc-sdk/anim-graph") != 0) return check_fail(&c, at, "is another format", "\"npc-sdk/anim-graph\"");
    path_key(at, path, "version");
    if (check_number(&c, json_get(doc, "version"), at, 1.0, 1.0, 0, &version)) return -1;
    path_key(at, path, "name");
    if (check_string(&c, json_get(doc, "name"), at, &text)) return -1;
    if ((v = json_get(doc, "description"))) {
        path_key(at, path, "description");
        if (check_string(&c, v, at, &text)) return -1;
    }
    states = json_get(doc, "states");
    path_key(at, path, "states");
    if (check_array(&c, states, at, 1)) return -1;
    if (states->count > 10000) return check_fail(&c, at, "has more than 10000 states", NULL);
    for (k = 0; k < states->count; k++) {
        const json_value *ev = json_get(&states->items[k], "events");
        if (ev && ev->type == JSON_ARRAY) total_events += (int)ev->count;
    }
    n = (int)states->count;
    g->states = calloc((size_t)n, sizeof *g->states);
    g->events = calloc((size_t)total_events + 1, sizeof *g->events);
    g->event_names = calloc((size_t)total_events + 1, sizeof *g->event_names);
    if (!g->states || !g->events || !g->event_names) goto oom;
    for (i = 0; i < n; i++) {
        path_index(ip, at, (size_t)i);
        g->state_count = i + 1; /* so anim_graph_free frees what was copied */
        if (load_state(&c, g, &states->items[i], ip, i)) goto fail;
    }
    path_key(at, path, "initial");
    if (state_ref(&c, g, json_get(doc, "initial"), at, &g->initial)) goto fail;
    transitions = json_get(doc, "transitions");
    path_key(at, path, "transitions");
    if (check_array(&c, transitions, at, 0)) goto fail;
    g->transition_count = (int)transitions->count;
    g->transitions = calloc((size_t)g->transition_count + 1, sizeof *g->transitions);
    sources = malloc((size_t)n * ((size_t)g->transition_count + 1));
    g->outgoing_start = calloc((size_t)n + 1, sizeof *g->outgoing_start);
    g->outgoing = calloc((size_t)n * ((size_t)g->transition_count + 1), sizeof *g->outgoing);
    if (!g->transitions || !sources || !g->outgoing_start || !g->outgoing) goto oom;
    for (j = 0; j < g->transition_count; j++) {
        anim_transition *t = &g->transitions[j];
        unsigned char *src = sources + (size_t)j * (size_t)n;
        path_index(ip, at, (size_t)j);
        if (load_transition(&c, g, &transitions->items[j], ip, t, src, &any)) goto fail;
        if (t->has_commands && !any) {
            for (i = 0; i < n; i++) {
                if (src[i] && !g->states[i].interruptible) {
                    char cp[CHECK_PATH], why[CHECK_PATH + 96];
                    path_key(cp, ip, "conditions.command");
                    snprintf(why, sizeof why, "never fires from %s: that state is not interruptible, so it "
                             "ignores commands", g->states[i].name);
                    check_fail(&c, cp, why, "no command condition on transitions leaving a locked state");
                    goto fail;
                }
            }
        }
    }
    /* outgoing(i): transitions with target != i from i (or from "*"), in document order */
    for (i = 0, k = 0; i < n; i++) {
        g->outgoing_start[i] = (int)k;
        for (j = 0; j < g->transition_count; j++)
            if (g->transitions[j].target != i && sources[(size_t)j * (size_t)n + (size_t)i]) g->outgoing[k++] = j;
    }
    g->outgoing_start[n] = (int)k;
    {
        /* every state reachable from the initial one; every locked state has an exit without a command */
        unsigned char *seen = calloc((size_t)n, 1);
        int *stack = malloc((size_t)n * sizeof *stack), top = 0;
        if (!seen || !stack) {
            free(seen);
            free(stack);
            goto oom;
        }
        seen[g->initial] = 1;
        stack[top++] = g->initial;
        while (top) {
            int s = stack[--top];
            for (j = g->outgoing_start[s]; j < g->outgoing_start[s + 1]; j++) {
                int t = g->transitions[g->outgoing[j]].target;
                if (!seen[t]) {
                    seen[t] = 1;
                    stack[top++] = t;
                }
            }
        }
        for (i = 0; i < n; i++) {
            int exits = 0;
            path_key(at, path, "states");
            path_index(ip, at, (size_t)i);
            if (!seen[i]) {
                free(seen);
                free(stack);
                check_fail(&c, ip, "state unreachable from the initial state", "a transition that leads to it");
                goto fail;
            }
            for (j = g->outgoing_start[i]; j < g->outgoing_start[i + 1]; j++)
                exits += !g->transitions[g->outgoing[j]].has_commands;
            if (!g->states[i].interruptible && !exits) {
                free(seen);
                free(stack);
                check_fail(&c, ip, "locked state (interruptible: false) with no transition out that does not "
                           "depend on a command", "a transition without a command condition leaving it");
                goto fail;
            }
        }
        free(seen);
        free(stack);
    }
    free(sources);
    return 0;
oom:
    check_fail(&c, path, "out of memory", NULL);
fail:
    free(sources);
    anim_graph_free(g);
    return -1;
}

void anim_graph_free(anim_graph *g) {
    int i;
    if (!g) return;
    for (i = 0; g->states && i < g->state_count; i++) {
        free(g->states[i].name);
        free(g->states[i].clip);
    }
    for (i = 0; g->event_names && i < g->event_name_count; i++) free(g->event_names[i]);
    free(g->states);
    free(g->events);
    free(g->event_names);
    free(g->transitions);
    free(g->outgoing);
    free(g->outgoing_start);
    memset(g, 0, sizeof *g);
}

int anim_graph_event_id(const anim_graph *g, const char *name) {
    int i;
    for (i = 0; i < g->event_name_count; i++)
        if (strcmp(g->event_names[i], name) == 0) return i;
    return -1;
}

static void enter(anim_player *p, int state, double blend, int previous) {
    p->state = state;
    p->time = 0.0;
    p->first_tick = 1;
    p->blend = blend;
    p->previous = previous;
}

void anim_player_reset(anim_player *p, const anim_graph *g) {
    p->graph = g;
    enter(p, g->initial, 0.0, -1);
}

static int vz_sign(double vz) {
    if (vz > ANIM_VZ_EPSILON) return 1;
    if (vz < -ANIM_VZ_EPSILON) return -1;
    return 0;
}

int anim_player_update(anim_player *p, int command, int grounded, double vz, double dt, int *events, int capacity,
                       int watch, int *seen) {
    const anim_graph *g = p->graph;
    const anim_state *s = &g->states[p->state];
    int offered = s->interruptible, sign = vz_sign(vz), j, fired = 0, e;
    int finished = p->time >= s->duration - ANIM_TIME_EPSILON;
    double t0, t1, d;
    for (j = g->outgoing_start[p->state]; j < g->outgoing_start[p->state + 1]; j++) {
        const anim_transition *t = &g->transitions[g->outgoing[j]];
        if (t->has_commands && (!offered || !(t->commands & (1u << (command + 1))))) continue;
        if (t->grounded >= 0 && t->grounded != (grounded != 0)) continue;
        if (t->vz_sign != -2 && t->vz_sign != sign) continue;
        if (p->time < t->min_time - ANIM_TIME_EPSILON) continue;
        if (t->finished >= 0 && t->finished != finished) continue;
        enter(p, t->target, t->blend, p->state);
        break;
    }
    t0 = p->time;
    t1 = p->time + dt;
    s = &g->states[p->state];
    p->time = t1;
    if (!s->event_count) {
        p->first_tick = 0;
        return 0;
    }
    d = s->duration;
    if (!s->loop) {
        for (e = 0; e < s->event_count; e++) {
            const anim_event *ev = &g->events[s->first_event + e];
            double at = ev->time * d;
            if ((p->first_tick || t0 + ANIM_TIME_EPSILON < at) && at <= t1 + ANIM_TIME_EPSILON) {
                if (fired < capacity) events[fired] = ev->name;
                if (ev->name == watch) *seen = 1;
                fired++;
            }
        }
    } else {
        /* occurrences k of each event at at + k d, k in (lo, hi], merged in time order; equal times
         * keep the events' order (Python sorts the (time, name) list stably) */
        enum { MERGE = ANIM_MAX_LOOP_EVENTS };
        double next[MERGE];
        long k_next[MERGE], k_hi[MERGE];
        int m = s->event_count < MERGE ? s->event_count : MERGE;
        for (e = 0; e < m; e++) {
            double at = g->events[s->first_event + e].time * d;
            long hi = (long)floor((t1 + ANIM_TIME_EPSILON - at) / d);
            long lo = p->first_tick ? -1 : (long)floor((t0 + ANIM_TIME_EPSILON - at) / d);
            k_next[e] = lo + 1 < 0 ? 0 : lo + 1;
            k_hi[e] = hi;
            next[e] = at + (double)k_next[e] * d;
        }
        for (;;) {
            int best = -1;
            for (e = 0; e < m; e++)
                if (k_next[e] <= k_hi[e] && (best < 0 || next[e] < next[best])) best = e;
            if (best < 0) break;
            {
                int name = g->events[s->first_event + best].name;
                if (fired < capacity) events[fired] = name;
                if (name == watch) *seen = 1;
                fired++;
            }
            k_next[best]++;
            next[best] = g->events[s->first_event + best].time * d + (double)k_next[best] * d;
        }
    }
    p->first_tick = 0;
    return fired;
}

double anim_player_normalized_time(const anim_player *p) {
    const anim_state *s = &p->graph->states[p->state];
    double r;
    if (s->loop) return fmod(p->time, s->duration) / s->duration;
    r = p->time / s->duration;
    return r < 1.0 ? r : 1.0;
}

double anim_player_blend_weight(const anim_player *p) {
    double w;
    if (p->previous < 0 || p->blend <= 0.0) return 1.0;
    w = p->time / p->blend;
    return w < 1.0 ? w : 1.0;
}
