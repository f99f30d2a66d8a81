/* Sensing in the native core: a level file (spec/level.md), memory-mapped, and the ray-cast image
 * and support height of npc_sdk/sim_reference/raycast.py and world.py with the same arithmetic. */
#if !defined(_WIN32)
#define _POSIX_C_SOURCE 200809L
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#if defined(_WIN32)
#include <windows.h>
#else
#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#endif

#include "error.h"
#include "npc_runtime.h"

#define LEVEL_VERSION 1
#define N_ARRAYS 13
#define HEADER_SIZE (8 + 4 * 10 + 8 + 8 * N_ARRAYS)
#define EPS_DIR 1e-12
/* Python's min(a, b) and max(a, b) (the first of equals), inline: libm's fmin and fmax are calls. */
#define PMIN(a, b) ((b) < (a) ? (b) : (a))
#define PMAX(a, b) ((b) > (a) ? (b) : (a))

typedef struct {
    double x0, y0, x1, y1, low, top;
    int32_t kind, up, steps, pad;
} incline_t; /* ramps (kind 1) and stairs (kind 2) */

typedef struct {
    uint32_t solid;
    float centre;
} incline_entry_t;

typedef struct {
    double top;
    uint32_t first, count;
} outline_t; /* a flat-topped solid whose outline crosses cells */

struct npc_level {
    void *map;
    size_t size;
#if defined(_WIN32)
    HANDLE file, mapping;
#endif
    uint32_t nx, ny, layers, block, nbx, nby, n_inclines, n_outlines, n_points;
    double cell;
    const uint8_t *count, *code;
    const float *bottom, *top;
    const double *bmin, *bmax;
    const incline_t *inclines;
    const uint32_t *incline_index;
    const incline_entry_t *incline_entries;
    const outline_t *outlines;
    const double *points;
    const uint32_t *outline_index, *outline_entries;
    double dirs[NPC_IMAGE_SIZE][NPC_IMAGE_SIZE][3]; /* the camera's unit rays (forward, left, up) */
};

static uint32_t u32_at(const unsigned char *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static uint64_t u64_at(const unsigned char *p) { return (uint64_t)u32_at(p) | ((uint64_t)u32_at(p + 4) << 32); }

static void camera_directions(npc_level *lv) {
    /* raycast.camera_directions: the symmetric frustum of NPC_FIELD_OF_VIEW, row 0 up, column 0 left */
    const double k = tan(NPC_FIELD_OF_VIEW / 2);
    int r, q;
    for (r = 0; r < NPC_IMAGE_SIZE; r++) {
        for (q = 0; q < NPC_IMAGE_SIZE; q++) {
            double u = 1 - (q + 0.5) * 2 / NPC_IMAGE_SIZE, v = 1 - (r + 0.5) * 2 / NPC_IMAGE_SIZE;
            double d0 = 1.0, d1 = k * u, d2 = k * v;
            double n = sqrt(d0 * d0 + d1 * d1 + d2 * d2);
            lv->dirs[r][q][0] = d0 / n;
            lv->dirs[r][q][1] = d1 / n;
            lv->dirs[r][q][2] = d2 / n;
        }
    }
}

static void unmap(npc_level *lv) {
    if (!lv->map) return;
#if defined(_WIN32)
    UnmapViewOfFile(lv->map);
    CloseHandle(lv->mapping);
    CloseHandle(lv->file);
#else
    munmap(lv->map, lv->size);
#endif
    lv->map = NULL;
}

static int map_file(npc_level *lv, const char *path) {
#if defined(_WIN32)
    LARGE_INTEGER size;
    lv->file = CreateFileA(path, GENERIC_READ, FILE_SHARE_READ, NULL, OPEN_EXISTING, FILE_ATTRIBUTE_NORMAL, NULL);
    if (lv->file == INVALID_HANDLE_VALUE) return npc_fail(NPC_ERR_IO, "npc_level_load: %s: cannot be opened", path);
    if (!GetFileSizeEx(lv->file, &size) || size.QuadPart < HEADER_SIZE) {
        CloseHandle(lv->file);
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: is shorter than a level file's header", path);
    }
    lv->size = (size_t)size.QuadPart;
    lv->mapping = CreateFileMappingA(lv->file, NULL, PAGE_READONLY, 0, 0, NULL);
    lv->map = lv->mapping ? MapViewOfFile(lv->mapping, FILE_MAP_READ, 0, 0, 0) : NULL;
    if (!lv->map) {
        if (lv->mapping) CloseHandle(lv->mapping);
        CloseHandle(lv->file);
        return npc_fail(NPC_ERR_IO, "npc_level_load: %s: cannot be memory-mapped", path);
    }
#else
    struct stat st;
    int fd = open(path, O_RDONLY);
    if (fd < 0) return npc_fail(NPC_ERR_IO, "npc_level_load: %s: cannot be opened", path);
    if (fstat(fd, &st) != 0 || st.st_size < HEADER_SIZE) {
        close(fd);
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: is shorter than a level file's header", path);
    }
    lv->size = (size_t)st.st_size;
    lv->map = mmap(NULL, lv->size, PROT_READ, MAP_SHARED, fd, 0);
    close(fd);
    if (lv->map == MAP_FAILED) {
        lv->map = NULL;
        return npc_fail(NPC_ERR_IO, "npc_level_load: %s: cannot be memory-mapped", path);
    }
#endif
    return NPC_OK;
}

/* Array `i` of the header: its offset, checked to hold `bytes` inside the file at 8-byte alignment. */
static const void *array_at(const npc_level *lv, const unsigned char *h, int i, uint64_t bytes, const char *path,
                            const char *name, int *status) {
    static const int base = 8 + 4 * 10 + 8;
    uint64_t off = u64_at(h + base + 8 * i);
    if (*status != NPC_OK) return NULL;
    if (off % 8 || off < HEADER_SIZE || off > lv->size || bytes > lv->size - off) {
        *status = npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: array %s at offset %llu (%llu bytes) lies outside "
                           "the file (%llu bytes) or off an 8-byte boundary", path, name, (unsigned long long)off,
                           (unsigned long long)bytes, (unsigned long long)lv->size);
        return NULL;
    }
    return (const unsigned char *)lv->map + off;
}

static int check_index(const uint32_t *index, uint64_t cells, uint32_t entries, const char *path, const char *name) {
    uint64_t c;
    if (index[0] != 0) return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: %s[0] is %u, expected 0", path, name, index[0]);
    for (c = 0; c < cells; c++) {
        if (index[c + 1] < index[c] || index[c + 1] > entries)
            return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: %s[%llu] is %u, expected %u..%u", path, name,
                            (unsigned long long)(c + 1), index[c + 1], index[c], entries);
    }
    return NPC_OK;
}

static int layout(npc_level *lv, const char *path) {
    const unsigned char *h = (const unsigned char *)lv->map;
    uint64_t cells, layered, blocks;
    uint32_t i, n_incline_entries, n_outline_entries;
    int st = NPC_OK;
    if (memcmp(h, "NPCLEVEL", 8) != 0)
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: is not a level file (its first bytes are not NPCLEVEL)", path);
    if (u32_at(h + 8) != LEVEL_VERSION)
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: version is %u, expected %d", path, u32_at(h + 8),
                        LEVEL_VERSION);
    lv->nx = u32_at(h + 12), lv->ny = u32_at(h + 16), lv->layers = u32_at(h + 20), lv->block = u32_at(h + 24);
    lv->nbx = u32_at(h + 28), lv->nby = u32_at(h + 32), lv->n_inclines = u32_at(h + 36);
    lv->n_outlines = u32_at(h + 40), lv->n_points = u32_at(h + 44);
    memcpy(&lv->cell, h + 48, sizeof(double));
    if (!lv->nx || !lv->ny || lv->nx > 100000 || lv->ny > 100000)
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: grid is %u x %u cells, expected 1..100000 each", path,
                        lv->nx, lv->ny);
    if (!lv->layers || lv->layers > 255 || !lv->block || lv->nbx != (lv->nx + lv->block - 1) / lv->block ||
        lv->nby != (lv->ny + lv->block - 1) / lv->block)
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: layers %u, block %u or blocks %u x %u do not fit the grid",
                        path, lv->layers, lv->block, lv->nbx, lv->nby);
    if (!(lv->cell > 0 && lv->cell < 1000))
        return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: cell is %g m, expected (0, 1000)", path, lv->cell);
    cells = (uint64_t)lv->nx * lv->ny, layered = cells * lv->layers, blocks = (uint64_t)lv->nbx * lv->nby;
    lv->count = array_at(lv, h, 0, cells, path, "count", &st);
    lv->bottom = array_at(lv, h, 1, 4 * layered, path, "bottom", &st);
    lv->top = array_at(lv, h, 2, 4 * layered, path, "top", &st);
    lv->code = array_at(lv, h, 3, layered, path, "code", &st);
    lv->bmin = array_at(lv, h, 4, 8 * blocks, path, "block_min", &st);
    lv->bmax = array_at(lv, h, 5, 8 * blocks, path, "block_max", &st);
    lv->inclines = array_at(lv, h, 6, (uint64_t)sizeof(incline_t) * lv->n_inclines, path, "inclines", &st);
    lv->incline_index = array_at(lv, h, 7, 4 * (cells + 1), path, "incline_index", &st);
    if (st != NPC_OK) return st;
    n_incline_entries = lv->incline_index[cells];
    lv->incline_entries = array_at(lv, h, 8, (uint64_t)sizeof(incline_entry_t) * n_incline_entries, path,
                                   "incline_entries", &st);
    lv->outlines = array_at(lv, h, 9, (uint64_t)sizeof(outline_t) * lv->n_outlines, path, "outlines", &st);
    lv->points = array_at(lv, h, 10, 16 * (uint64_t)lv->n_points, path, "outline_points", &st);
    lv->outline_index = array_at(lv, h, 11, 4 * (cells + 1), path, "outline_index", &st);
    if (st != NPC_OK) return st;
    n_outline_entries = lv->outline_index[cells];
    lv->outline_entries = array_at(lv, h, 12, 4 * (uint64_t)n_outline_entries, path, "outline_entries", &st);
    if (st != NPC_OK) return st;
    for (i = 0; i < cells; i++) {
        if (lv->count[i] > lv->layers)
            return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: count[%u] is %u, expected at most %u layers", path, i,
                            lv->count[i], lv->layers);
    }
    if ((st = check_index(lv->incline_index, cells, n_incline_entries, path, "incline_index")) != NPC_OK) return st;
    if ((st = check_index(lv->outline_index, cells, n_outline_entries, path, "outline_index")) != NPC_OK) return st;
    for (i = 0; i < n_incline_entries; i++) {
        if (lv->incline_entries[i].solid >= lv->n_inclines)
            return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: incline_entries[%u] names incline %u of %u", path, i,
                            lv->incline_entries[i].solid, lv->n_inclines);
    }
    for (i = 0; i < lv->n_inclines; i++) {
        const incline_t *s = &lv->inclines[i];
        if ((s->kind != 1 && s->kind != 2) || s->up < 0 || s->up > 3 || (s->kind == 2 && s->steps < 1) ||
            !(s->x1 > s->x0 && s->y1 > s->y0))
            return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: inclines[%u] is not a ramp or stairs over a rectangle",
                            path, i);
    }
    for (i = 0; i < n_outline_entries; i++) {
        if (lv->outline_entries[i] >= lv->n_outlines)
            return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: outline_entries[%u] names outline %u of %u", path, i,
                            lv->outline_entries[i], lv->n_outlines);
    }
    for (i = 0; i < lv->n_outlines; i++) {
        const outline_t *o = &lv->outlines[i];
        if (o->count < 3 || o->first > lv->n_points || o->count > lv->n_points - o->first)
            return npc_fail(NPC_ERR_RANGE, "npc_level_load: %s: outlines[%u] has points %u..%u of %u", path, i,
                            o->first, o->first + o->count, lv->n_points);
    }
    return NPC_OK;
}

int npc_level_load(const char *path, npc_level **out) {
    npc_level *lv;
    int st;
    if (!path || !out) return npc_fail(NPC_ERR_ARGUMENT, "npc_level_load: %s is NULL", path ? "out" : "path");
    lv = calloc(1, sizeof *lv);
    if (!lv) return npc_fail(NPC_ERR_INTERNAL, "npc_level_load: out of memory");
    if ((st = map_file(lv, path)) != NPC_OK || (st = layout(lv, path)) != NPC_OK) {
        unmap(lv);
        free(lv);
        return st;
    }
    camera_directions(lv);
    *out = lv;
    return npc_ok();
}

int npc_level_destroy(npc_level *level) {
    if (!level) return npc_fail(NPC_ERR_ARGUMENT, "npc_level_destroy: level is NULL");
    unmap(level);
    free(level);
    return npc_ok();
}

int npc_level_size(const npc_level *level, int32_t *nx_out, int32_t *ny_out, double *cell_out) {
    if (!level || !nx_out || !ny_out || !cell_out) return npc_fail(NPC_ERR_ARGUMENT, "npc_level_size: a NULL argument");
    *nx_out = (int32_t)level->nx, *ny_out = (int32_t)level->ny, *cell_out = level->cell;
    return npc_ok();
}

/* ------------------------------------------------------------------------------------------------
 * The support height (world.World.support_height)
 * ------------------------------------------------------------------------------------------------ */

/* Python's float floor division x // c, bit for bit (CPython's float_floor_div). */
static double py_floordiv(double vx, double wx) {
    double mod = fmod(vx, wx), div = (vx - mod) / wx, floordiv;
    if (mod) {
        if ((wx < 0) != (mod < 0)) div -= 1.0;
    }
    if (div) {
        floordiv = floor(div);
        if (div - floordiv > 0.5) floordiv += 1.0;
    } else {
        floordiv = copysign(0.0, vx / wx);
    }
    return floordiv;
}

static double incline_surface(const incline_t *s, double x, double y) {
    /* scene.Solid.surface */
    double span, f;
    if (s->up <= 1) {
        span = s->x1 - s->x0;
        f = s->up == 0 ? (x - s->x0) / span : (s->x1 - x) / span;
    } else {
        span = s->y1 - s->y0;
        f = s->up == 2 ? (y - s->y0) / span : (s->y1 - y) / span;
    }
    f = PMIN(PMAX(f, 0.0), 1.0);
    if (s->kind == 1) return s->low + (s->top - s->low) * f;
    {
        int k = (int)(f * s->steps);
        if (k > s->steps - 1) k = s->steps - 1;
        return s->low + (s->top - s->low) * (k + 1) / s->steps;
    }
}

static int inside_outline(const double *pts, uint32_t n, double x, double y) {
    /* world._inside: the even-odd rule */
    int inside = 0;
    uint32_t i;
    for (i = 0; i < n; i++) {
        double xa = pts[2 * i], ya = pts[2 * i + 1];
        uint32_t j = i ? i - 1 : n - 1;
        double xb = pts[2 * j], yb = pts[2 * j + 1];
        if ((ya > y) != (yb > y) && x < xa + (y - ya) * (xb - xa) / (yb - ya)) inside = !inside;
    }
    return inside;
}

int npc_level_support_height(const npc_level *level, double x, double y, double z, double step, int32_t n_boxes,
                             const double *boxes, double *height_out) {
    double limit, best = 0.0, fx, fy;
    int32_t b;
    if (!level || !height_out || (n_boxes > 0 && !boxes))
        return npc_fail(NPC_ERR_ARGUMENT, "npc_level_support_height: a NULL argument");
    if (n_boxes < 0) return npc_fail(NPC_ERR_ARGUMENT, "npc_level_support_height: n_boxes is %d", (int)n_boxes);
    if (!isfinite(x) || !isfinite(y) || !isfinite(z) || !isfinite(step))
        return npc_fail(NPC_ERR_RANGE, "npc_level_support_height: the position or step is not finite");
    limit = z + step;
    fx = py_floordiv(x, level->cell), fy = py_floordiv(y, level->cell);
    if (fx >= 0 && fy >= 0 && fx < level->nx && fy < level->ny) {
        uint32_t ix = (uint32_t)fx, iy = (uint32_t)fy, c = iy * level->nx + ix, k, e;
        uint64_t plane = (uint64_t)level->nx * level->ny;
        for (k = 0; k < level->count[c]; k++) {
            double t = (double)level->top[k * plane + c];
            for (e = level->incline_index[c]; e < level->incline_index[c + 1]; e++) {
                const incline_entry_t *en = &level->incline_entries[e];
                if (fabs(t - (double)en->centre) < 1e-4) { /* this span's top is that solid's surface */
                    t = incline_surface(&level->inclines[en->solid], x, y);
                    break;
                }
            }
            if (best < t && t <= limit) best = t;
        }
        for (e = level->outline_index[c]; e < level->outline_index[c + 1]; e++) {
            const outline_t *o = &level->outlines[level->outline_entries[e]];
            if (best < o->top && o->top <= limit && inside_outline(level->points + 2 * o->first, o->count, x, y))
                best = o->top;
        }
    }
    for (b = 0; b < n_boxes; b++) {
        const double *o = boxes + 7 * b;
        if (o[0] <= x && x <= o[3] && o[1] <= y && y <= o[4] && best < o[5] && o[5] <= limit) best = o[5];
    }
    *height_out = best;
    return npc_ok();
}

/* ------------------------------------------------------------------------------------------------
 * The image (raycast._cast): rays through the frustum, tested analytically against the ground, the
 * goal cylinder and the boxes, and against the heightfield by a two-level DDA per image column
 * ------------------------------------------------------------------------------------------------ */

static double ray_cylinder(double ox, double oy, double oz, double dx, double dy, double dz, const double *g) {
    double best = INFINITY, px = ox - g[0], py = oy - g[1], a = dx * dx + dy * dy;
    double c = px * px + py * py - g[3] * g[3];
    if (a > EPS_DIR) {
        double b = px * dx + py * dy, disc = b * b - a * c;
        if (disc >= 0.0) {
            double t = (-b - sqrt(disc)) / a;
            if (t < 0.0 && c <= 0.0) t = 0.0; /* the origin is inside the infinite cylinder */
            if (t >= 0.0) {
                double zz = oz + dz * t;
                if (g[2] <= zz && zz <= g[2] + g[4]) best = t;
            }
        }
    }
    if (fabs(dz) > EPS_DIR) { /* the caps: the bottom one from below, the top one from above */
        double t = ((dz > 0.0 ? g[2] : g[2] + g[4]) - oz) / dz;
        if (0.0 <= t && t < best) {
            double qx = px + dx * t, qy = py + dy * t;
            if (qx * qx + qy * qy <= g[3] * g[3]) best = t;
        }
    }
    return best;
}

static void slab(double o, double d, double lo, double hi, double *tmin, double *tmax) {
    double ta, tb;
    if (fabs(d) < EPS_DIR) {
        if (o < lo || o > hi) *tmin = 1.0, *tmax = 0.0;
        return;
    }
    ta = (lo - o) / d, tb = (hi - o) / d;
    if (ta > tb) {
        double s = ta;
        ta = tb, tb = s;
    }
    *tmin = PMAX(*tmin, ta), *tmax = PMIN(*tmax, tb);
}

static double ray_box(double ox, double oy, double oz, double dx, double dy, double dz, const double *b) {
    double tmin = 0.0, tmax = INFINITY;
    slab(ox, dx, b[0], b[3], &tmin, &tmax);
    slab(oy, dy, b[1], b[4], &tmin, &tmax);
    slab(oz, dz, b[2], b[5], &tmin, &tmax);
    return tmin <= tmax ? tmin : INFINITY;
}

typedef struct {
    long i;
    int step;
    double next, delta;
} dda_t;

static dda_t dda_setup(double o, double d, double t_start, double size) {
    dda_t s;
    s.i = (long)floor((o + d * (t_start + 1e-7)) / size);
    if (d > 0.0) {
        s.step = 1, s.next = ((double)(s.i + 1) * size - o) / d, s.delta = size / d;
    } else if (d < 0.0) {
        s.step = -1, s.next = ((double)s.i * size - o) / d, s.delta = -size / d;
    } else {
        s.step = 0, s.next = INFINITY, s.delta = INFINITY;
    }
    return s;
}

static void dda_advance(dda_t *ax, dda_t *ay, double *s0) {
    if (ax->next < ay->next) {
        ax->i += ax->step, *s0 = ax->next, ax->next += ax->delta;
    } else {
        ay->i += ay->step, *s0 = ay->next, ay->next += ay->delta;
    }
}

typedef struct {
    double hn[NPC_IMAGE_SIZE], slope[NPC_IMAGE_SIZE], best[NPC_IMAGE_SIZE];
    int hit[NPC_IMAGE_SIZE], active[NPC_IMAGE_SIZE], n_active;
} column_t;

/* Test the column's active rows against cell (ix, iy) between horizontal metres c0 and c1. */
static void column_cell(const npc_level *lv, column_t *col, double oz, uint32_t ix, uint32_t iy, double c0, double c1) {
    uint64_t plane = (uint64_t)lv->nx * lv->ny, c = (uint64_t)iy * lv->nx + ix;
    int n = lv->count[c], j = 0, k;
    if (n == 0) return;
    while (j < col->n_active) {
        int r = col->active[j], found = 0;
        double sl, ca, cb, lo, hi;
        if (c0 >= col->best[r]) { /* past its nearest hit: this row is final */
            col->active[j] = col->active[--col->n_active];
            continue;
        }
        sl = col->slope[r], ca = oz + sl * c0, cb = oz + sl * PMIN(c1, col->best[r]);
        lo = PMIN(ca, cb), hi = PMAX(ca, cb);
        for (k = 0; k < n; k++) {
            double b = (double)lv->bottom[k * plane + c], tp = (double)lv->top[k * plane + c], th;
            if (hi >= b && lo <= tp) {
                if (b <= ca && ca <= tp)
                    th = c0;
                else if (ca > tp)
                    th = c0 + (tp - ca) / sl;
                else
                    th = c0 + (b - ca) / sl;
                if (th < col->best[r]) {
                    col->best[r] = th, col->hit[r] = lv->code[k * plane + c];
                    found = 1;
                }
            }
        }
        if (found)
            col->active[j] = col->active[--col->n_active];
        else
            j++;
    }
}

/* Walk the column's horizontal direction (ex, ey) block by block up to `reach`, cell by cell inside the
   blocks some active row's z range meets. */
static void column_walk(const npc_level *lv, column_t *col, double ox, double oy, double oz, double ex, double ey,
                        double reach) {
    double size = lv->cell * lv->block, s0 = 0.0;
    dda_t bx = dda_setup(ox, ex, 0.0, size), by = dda_setup(oy, ey, 0.0, size);
    while (s0 < reach && col->n_active > 0) {
        double s1 = PMIN(PMIN(bx.next, by.next), reach);
        if (bx.i >= 0 && bx.i < (long)lv->nbx && by.i >= 0 && by.i < (long)lv->nby) {
            double lo_b = lv->bmin[by.i * lv->nbx + bx.i], hi_b = lv->bmax[by.i * lv->nbx + bx.i];
            int meets = 0, j = 0;
            reach = 0.0;
            while (j < col->n_active) {
                int r = col->active[j];
                if (s0 >= col->best[r]) {
                    col->active[j] = col->active[--col->n_active];
                    continue;
                }
                reach = PMAX(reach, col->best[r]);
                if (!meets) {
                    double za = oz + col->slope[r] * s0, zb = oz + col->slope[r] * PMIN(s1, col->best[r]);
                    meets = PMIN(za, zb) <= hi_b && PMAX(za, zb) >= lo_b;
                }
                j++;
            }
            s1 = PMIN(s1, reach);
            if (meets) {
                dda_t cx = dda_setup(ox, ex, s0, lv->cell), cy = dda_setup(oy, ey, s0, lv->cell);
                double c0 = s0;
                while (c0 < s1 && col->n_active > 0) {
                    double c1 = PMIN(PMIN(cx.next, cy.next), s1);
                    if (cx.i >= 0 && cx.i < (long)lv->nx && cy.i >= 0 && cy.i < (long)lv->ny)
                        column_cell(lv, col, oz, (uint32_t)cx.i, (uint32_t)cy.i, c0, c1);
                    dda_advance(&cx, &cy, &c0);
                }
            }
        } else if ((bx.i < 0 && bx.step <= 0) || (bx.i >= (long)lv->nbx && bx.step >= 0) ||
                   (by.i < 0 && by.step <= 0) || (by.i >= (long)lv->nby && by.step >= 0)) {
            break; /* left the grid for good */
        }
        dda_advance(&bx, &by, &s0);
    }
}

int npc_level_image(const npc_level *level, const double *eye, double yaw, const double *goal, int32_t n_boxes,
                    const double *boxes, uint8_t *codes_out) {
    const int size = NPC_IMAGE_SIZE;
    double ox, oy, oz, cyw, syw;
    int q, r, i, n_visible = 0;
    int32_t k;
    int local[64], *visible = local;
    column_t col;
    if (!level || !eye || !codes_out || (n_boxes > 0 && !boxes))
        return npc_fail(NPC_ERR_ARGUMENT, "npc_level_image: a NULL argument");
    if (n_boxes < 0) return npc_fail(NPC_ERR_ARGUMENT, "npc_level_image: n_boxes is %d", (int)n_boxes);
    ox = eye[0], oy = eye[1], oz = eye[2];
    if (!isfinite(ox) || !isfinite(oy) || !isfinite(oz) || !isfinite(yaw))
        return npc_fail(NPC_ERR_RANGE, "npc_level_image: the eye or yaw is not finite");
    if (goal) {
        for (i = 0; i < 5; i++) {
            if (!isfinite(goal[i])) return npc_fail(NPC_ERR_RANGE, "npc_level_image: goal[%d] is not finite", i);
        }
    }
    for (k = 0; k < 7 * n_boxes; k++) {
        if (!isfinite(boxes[k])) return npc_fail(NPC_ERR_RANGE, "npc_level_image: boxes[%d] is not finite", (int)k);
    }
    cyw = cos(yaw), syw = sin(yaw);
    /* Boxes outside the frustum's 90-degree horizontal wedge meet no ray: test the others only, in
       their order (the first of equal distances wins, as in the sim). */
    if (n_boxes > (int32_t)(sizeof local / sizeof local[0]) && !(visible = malloc((size_t)n_boxes * sizeof *visible)))
        return npc_fail(NPC_ERR_INTERNAL, "npc_level_image: out of memory");
    for (k = 0; k < n_boxes; k++) {
        const double *b = boxes + 7 * k;
        int c, left = 1, right = 1, behind = 1;
        for (c = 0; c < 4; c++) {
            double dx = (c & 1 ? b[3] : b[0]) - ox, dy = (c & 2 ? b[4] : b[1]) - oy;
            double f = dx * cyw + dy * syw, l = -dx * syw + dy * cyw;
            left = left && l > f + 1e-9;
            right = right && l < -f - 1e-9;
            behind = behind && f < -1e-9;
        }
        if (!(left || right || behind)) visible[n_visible++] = k;
    }
    for (q = 0; q < size; q++) {
        /* every ray of a column shares its horizontal direction: the column walks the grid once */
        double f0 = level->dirs[0][q][0], l0 = level->dirs[0][q][1], h0 = sqrt(f0 * f0 + l0 * l0);
        double ex = (f0 * cyw - l0 * syw) / h0, ey = (f0 * syw + l0 * cyw) / h0, reach = 0.0;
        double dist_limit = NPC_MAX_RANGE;
        col.n_active = 0;
        for (r = 0; r < size; r++) {
            double f = level->dirs[r][q][0], lf = level->dirs[r][q][1], dz = level->dirs[r][q][2];
            double dx = f * cyw - lf * syw, dy = f * syw + lf * cyw, h = sqrt(f * f + lf * lf);
            double t_best = dist_limit;
            int code_best = 0;
            col.hn[r] = h, col.slope[r] = dz / h;
            if (dz < 0.0) {
                double tg = -oz / dz;
                if (tg < t_best) t_best = tg, code_best = NPC_CODE_GROUND;
            }
            if (goal) {
                double t = ray_cylinder(ox, oy, oz, dx, dy, dz, goal);
                if (t < t_best) t_best = t, code_best = NPC_CODE_GOAL;
            }
            for (i = 0; i < n_visible; i++) {
                const double *b = boxes + 7 * visible[i];
                double t = ray_box(ox, oy, oz, dx, dy, dz, b);
                if (t < t_best) t_best = t, code_best = (int)b[6];
            }
            codes_out[r * size + q] = (uint8_t)code_best;
            col.best[r] = t_best * h, col.hit[r] = -1;
            col.active[col.n_active++] = r;
            reach = PMAX(reach, col.best[r]);
        }
        column_walk(level, &col, ox, oy, oz, ex, ey, reach);
        for (r = 0; r < size; r++) {
            if (col.hit[r] >= 0) codes_out[r * size + q] = (uint8_t)col.hit[r];
        }
    }
    if (visible != local) free(visible);
    return npc_ok();
}
