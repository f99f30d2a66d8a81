/* Level 0: routes and each NPC's progress along one, the arithmetic of npc_sdk/runtime/route.py. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "error.h"
#include "npc_runtime.h"
#include "route.h"

enum { WALK, STEP_UP, JUMP_UP, DROP, GAP_JUMP };
#define BEHIND 5.0        /* route._BEHIND */
#define AHEAD 15.0        /* route._AHEAD */
#define HEIGHT_SLACK 0.3  /* route._HEIGHT_SLACK */

struct npc_route {
    int count;        /* M waypoints, M - 1 segments */
    double *pts;      /* 3 M */
    int32_t *kinds;   /* M */
    double *cum;      /* M: arc length to each waypoint */
    double *lengths;  /* M - 1 */
    double *rows;     /* 7 (M - 1): ax ay az dx dy dz dxy2 */
    int *next_action; /* M: first segment >= j whose link is a jump up, drop or gap jump; M - 1 if none */
    int *next_step;   /* M: the same for step_up */
};

static int is_action(int kind) { return kind == JUMP_UP || kind == DROP || kind == GAP_JUMP; }

int route_new(int count, const double *w, const int32_t *kinds, npc_route **out, char *error, size_t error_size) {
    npc_route *r;
    int i, n;
    char local[2];
    if (!error) {
        error = local;
        error_size = sizeof local;
    }
    if (error_size) error[0] = '\0';
    if (!out || !w) {
        snprintf(error, error_size, "npc_route_create: NULL %s", out ? "waypoints" : "out");
        return NPC_ERR_ARGUMENT;
    }
    *out = NULL;
    if (count < 2 || count > NPC_RT_MAX_WAYPOINTS) {
        snprintf(error, error_size, "route of %d waypoints, expected 2..%d", count, NPC_RT_MAX_WAYPOINTS);
        return NPC_ERR_RANGE;
    }
    for (i = 0; i < 3 * count; i++) {
        if (!isfinite(w[i])) {
            snprintf(error, error_size, "route waypoint %d is not finite", i / 3);
            return NPC_ERR_RANGE;
        }
        if (fabs(w[i]) > NPC_RT_MAX_COORDINATE) {
            snprintf(error, error_size, "route waypoint %d lies beyond 1e6 m", i / 3);
            return NPC_ERR_RANGE;
        }
    }
    for (i = 1; kinds && i < count; i++) {
        if (kinds[i] < 0 || kinds[i] >= NPC_RT_NUM_LINK_KINDS) {
            snprintf(error, error_size, "route link kind %d is %d, expected a code 0..4", i, kinds[i]);
            return NPC_ERR_RANGE;
        }
    }
    n = count - 1;
    r = calloc(1, sizeof *r);
    if (r) {
        r->pts = malloc(3 * (size_t)count * sizeof(double));
        r->kinds = malloc((size_t)count * sizeof(int32_t));
        r->cum = malloc((size_t)count * sizeof(double));
        r->lengths = malloc((size_t)n * sizeof(double));
        r->rows = malloc(7 * (size_t)n * sizeof(double));
        r->next_action = malloc((size_t)count * sizeof(int));
        r->next_step = malloc((size_t)count * sizeof(int));
    }
    if (!r || !r->pts || !r->kinds || !r->cum || !r->lengths || !r->rows || !r->next_action || !r->next_step) {
        route_free(r);
        snprintf(error, error_size, "npc_route_create: out of memory");
        return NPC_ERR_INTERNAL;
    }
    r->count = count;
    memcpy(r->pts, w, 3 * (size_t)count * sizeof(double));
    for (i = 0; i < count; i++) r->kinds[i] = (kinds && i > 0) ? kinds[i] : WALK;
    r->cum[0] = 0.0;
    for (i = 0; i < n; i++) {
        const double *a = r->pts + 3 * i, *b = a + 3;
        double dx = b[0] - a[0], dy = b[1] - a[1], dz = b[2] - a[2];
        double *row = r->rows + 7 * i;
        r->lengths[i] = sqrt(dx * dx + dy * dy + dz * dz);
        r->cum[i + 1] = r->cum[i] + r->lengths[i];
        row[0] = a[0];
        row[1] = a[1];
        row[2] = a[2];
        row[3] = dx;
        row[4] = dy;
        row[5] = dz;
        row[6] = dx * dx + dy * dy;
    }
    r->next_action[n] = r->next_step[n] = n;
    for (i = n - 1; i >= 0; i--) {
        r->next_action[i] = is_action(r->kinds[i + 1]) ? i : r->next_action[i + 1];
        r->next_step[i] = r->kinds[i + 1] == STEP_UP ? i : r->next_step[i + 1];
    }
    *out = r;
    return NPC_OK;
}

int npc_route_create(int32_t count, const double *w, const int32_t *kinds, npc_route **out) {
    char message[256];
    int rc = route_new(count, w, kinds, out, message, sizeof message);
    return rc ? npc_fail(rc, "%s", message) : npc_ok();
}

int npc_route_destroy(npc_route *r) {
    route_free(r);
    return npc_ok();
}

void route_free(npc_route *r) {
    if (!r) return;
    free(r->pts);
    free(r->kinds);
    free(r->cum);
    free(r->lengths);
    free(r->rows);
    free(r->next_action);
    free(r->next_step);
    free(r);
}

int npc_route_length(const npc_route *r, double *length_out) {
    if (!r || !length_out) return npc_fail(NPC_ERR_ARGUMENT, "npc_route_length: a NULL argument");
    *length_out = r->cum[r->count - 1];
    return npc_ok();
}

int npc_route_tracker_reset(npc_route_tracker *t, const npc_route *route) {
    if (!t || !route) return npc_fail(NPC_ERR_ARGUMENT, "npc_route_tracker_reset: a NULL argument");
    route_tracker_reset(t, route);
    return npc_ok();
}

void route_tracker_reset(npc_route_tracker *t, const npc_route *route) {
    t->route = route;
    t->segment = 0;
    t->progress = 0.0;
    t->started = 0;
    t->anchor = 0.0;
    t->stalled = 0.0;
}

/* bisect.bisect_right(a, x): how many of the sorted a[0..n) are <= x */
static int bisect_right(const double *a, int n, double x) {
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (x < a[mid]) hi = mid;
        else lo = mid + 1;
    }
    return lo;
}

/* bisect.bisect_left(a, x): how many are < x */
static int bisect_left(const double *a, int n, double x) {
    int lo = 0, hi = n;
    while (lo < hi) {
        int mid = (lo + hi) / 2;
        if (a[mid] < x) lo = mid + 1;
        else hi = mid;
    }
    return lo;
}

typedef struct {
    int j;
    double t, dh, dv, cost;
} nearest;

static nearest find_nearest(const npc_route *r, double px, double py, double pz, int lo, int hi) {
    nearest best;
    double best_cost = INFINITY;
    int k;
    best.j = lo;
    best.t = 0.0;
    best.dh = INFINITY;
    best.dv = 0.0;
    best.cost = INFINITY;
    for (k = lo; k < hi; k++) {
        const double *row = r->rows + 7 * k;
        double t = row[6] > 1e-12 ? ((px - row[0]) * row[3] + (py - row[1]) * row[4]) / row[6] : 0.0;
        double dh, dv, cost, over;
        t = t < 0.0 ? 0.0 : (t > 1.0 ? 1.0 : t);
        dh = hypot(px - (row[0] + t * row[3]), py - (row[1] + t * row[4]));
        dv = pz - (row[2] + t * row[5]);
        over = fabs(dv) - HEIGHT_SLACK;
        cost = dh + 2.0 * (over > 0.0 ? over : 0.0);
        if (cost <= best_cost + 1e-9) {
            best.j = k;
            best.t = t;
            best.dh = dh;
            best.dv = dv;
            best.cost = cost;
            if (cost < best_cost) best_cost = cost;
        }
    }
    return best;
}

static void point_at(const npc_route *r, double s, double *out) {
    int last = r->count - 1, j;
    double t;
    const double *row;
    if (s <= 0.0) {
        memcpy(out, r->pts, 3 * sizeof(double));
        return;
    }
    if (s >= r->cum[last]) {
        memcpy(out, r->pts + 3 * last, 3 * sizeof(double));
        return;
    }
    j = bisect_right(r->cum, r->count, s) - 1;
    if (j > r->count - 2) j = r->count - 2;
    t = r->lengths[j] > 0 ? (s - r->cum[j]) / r->lengths[j] : 0.0;
    row = r->rows + 7 * j;
    out[0] = row[0] + t * row[3];
    out[1] = row[1] + t * row[4];
    out[2] = row[2] + t * row[5];
}

int npc_route_tracker_update(npc_route_tracker *tr, const npc_observation_spec *spec, double x, double y, double z,
                             double elapsed, npc_route_features *f) {
    const npc_route *r;
    nearest nb;
    int nseg, last, j, m, fresh;
    double s;
    if (!tr || !tr->route || !spec || !f) return npc_fail(NPC_ERR_ARGUMENT, "npc_route_tracker_update: a NULL argument");
    if (!isfinite(x) || !isfinite(y) || !isfinite(z))
        return npc_fail(NPC_ERR_RANGE, "npc_route_tracker_update: the position is not finite");
    if (!(elapsed >= 0.0 && elapsed <= 1000.0))
        return npc_fail(NPC_ERR_RANGE, "npc_route_tracker_update: elapsed is %g, expected seconds in [0, 1000]", elapsed);
    fresh = !tr->started;
    r = tr->route;
    nseg = r->count - 1;
    last = r->count - 1;
    if (tr->started) {
        int lo = bisect_right(r->cum, r->count, tr->progress - BEHIND) - 1;
        int hi = bisect_left(r->cum, r->count, tr->progress + AHEAD);
        if (lo < 0) lo = 0;
        if (hi < lo + 1) hi = lo + 1;
        if (hi > nseg) hi = nseg;
        nb = find_nearest(r, x, y, z, lo, hi);
        if (nb.cost > spec->off_route_distance) nb = find_nearest(r, x, y, z, 0, nseg);
    } else {
        nb = find_nearest(r, x, y, z, 0, nseg);
        tr->started = 1;
    }
    tr->segment = j = nb.j;
    tr->progress = s = r->cum[j] + nb.t * r->lengths[j];
    f->segment = j;
    f->progress = s;
    f->off_route = nb.dh > spec->off_route_distance || fabs(nb.dv) > spec->off_route_height;
    if (is_action(r->kinds[j + 1])) {
        memcpy(f->target, r->pts + 3 * (j + 1), 3 * sizeof(double));
    } else {
        double stop, want;
        m = r->next_action[j];
        stop = m < last ? r->cum[m] : r->cum[last];
        want = s + spec->lookahead;
        point_at(r, want < stop ? want : stop, f->target);
    }
    m = r->next_action[j];
    if (m >= last || r->cum[m] - s > spec->link_horizon) {
        m = r->next_step[j];
        if (m >= last || r->cum[m] - s > spec->link_horizon) m = -1;
    }
    if (m >= 0) {
        double d = r->cum[m] - s;
        f->next_kind = r->kinds[m + 1];
        f->next_distance = d > 0.0 ? d : 0.0;
        memcpy(f->next_end, r->pts + 3 * (m + 1), 3 * sizeof(double));
    } else {
        f->next_kind = WALK;
        f->next_distance = spec->link_horizon;
        memcpy(f->next_end, f->target, 3 * sizeof(double));
    }
    f->remaining = r->cum[last] - s > 0.0 ? r->cum[last] - s : 0.0;
    f->has_goal = spec->goal_horizon > 0.0 && spec->goal_horizon < f->remaining;
    if (f->has_goal) point_at(r, s + spec->goal_horizon, f->goal);
    /* the blocked rule (route.RouteTracker._stall): off the route, the host plans anyway */
    if (fresh || f->off_route || s >= tr->anchor + NPC_RT_BLOCKED_PROGRESS) {
        tr->anchor = s;
        tr->stalled = 0.0;
        f->blocked = 0;
    } else {
        tr->stalled += elapsed;
        f->blocked = tr->stalled >= NPC_RT_BLOCKED_SECONDS - 1e-9;
    }
    if (f->blocked) point_at(r, s + NPC_RT_BLOCKED_AHEAD, f->blocked_at);
    else f->blocked_at[0] = f->blocked_at[1] = f->blocked_at[2] = 0.0;
    return npc_ok();
}

int npc_route_frame(const npc_observation_spec *spec, const npc_route_features *ft, double px, double py, double pz,
                    double yaw, float *f) {
    double c, s, dx, dy, dz, dist, ex, ey, reach, r;
    int i, k;
    if (!spec || !ft || !f) return npc_fail(NPC_ERR_ARGUMENT, "npc_route_frame: a NULL argument");
    if (!isfinite(px) || !isfinite(py) || !isfinite(pz) || !isfinite(yaw))
        return npc_fail(NPC_ERR_RANGE, "npc_route_frame: the pose is not finite");
    if (ft->next_kind < 0 || ft->next_kind >= NPC_RT_NUM_LINK_KINDS)
        return npc_fail(NPC_ERR_RANGE, "npc_route_frame: next_kind is %d, expected 0..4", (int)ft->next_kind);
    c = cos(yaw);
    s = sin(yaw);
    dx = ft->target[0] - px;
    dy = ft->target[1] - py;
    dz = ft->target[2] - pz;
    dist = sqrt(dx * dx + dy * dy + dz * dz);
    if (dist > 1e-9) {
        f[0] = (float)((c * dx + s * dy) / dist);
        f[1] = (float)((-s * dx + c * dy) / dist);
        f[2] = (float)(dz / dist);
    } else {
        f[0] = f[1] = f[2] = 0.0f;
    }
    r = hypot(dx, dy) / spec->route_distance_scale;
    f[3] = (float)(r < 1.0 ? r : 1.0);
    r = dz / spec->route_height_scale;
    f[4] = (float)(r < -1.0 ? -1.0 : (r > 1.0 ? 1.0 : r));
    for (k = 0; k < NPC_RT_NUM_LINK_KINDS; k++) f[5 + k] = k == ft->next_kind ? 1.0f : 0.0f;
    i = 5 + NPC_RT_NUM_LINK_KINDS;
    r = ft->next_distance / spec->link_horizon;
    f[i] = (float)(r < 1.0 ? r : 1.0);
    ex = ft->next_end[0] - px;
    ey = ft->next_end[1] - py;
    reach = hypot(ex, ey);
    if (reach > 1e-9) {
        f[i + 1] = (float)((c * ex + s * ey) / reach);
        f[i + 2] = (float)((-s * ex + c * ey) / reach);
    } else {
        f[i + 1] = f[i + 2] = 0.0f;
    }
    r = reach / spec->route_distance_scale;
    f[i + 3] = (float)(r < 1.0 ? r : 1.0);
    r = ft->remaining;
    if (spec->goal_horizon > 0.0 && r > spec->goal_horizon) r = spec->goal_horizon; /* the route goal's */
    r /= spec->remaining_scale;
    f[i + 4] = (float)(r < 1.0 ? r : 1.0);
    f[i + 5] = ft->off_route ? 1.0f : 0.0f;
    return NPC_OK;
}
