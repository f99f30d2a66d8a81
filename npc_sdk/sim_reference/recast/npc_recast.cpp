// npc-sdk's shim over Recast/Detour (recastnavigation 1.5): bake a tiled NavMesh from a scene's
// triangles with off-mesh links, and answer path queries with each link's kind, through a plain C
// interface (npc_recast.h) that cffi loads. Recast's axes are y up: the caller passes (x, z, -y) of
// the SDK's (x, y, z), a rotation, so a top face's winding keeps its normal up.
#include <math.h>
#include <stdio.h>
#include <string.h>

#include <new>
#include <vector>

#include "DetourCommon.h"
#include "DetourNavMesh.h"
#include "DetourNavMeshBuilder.h"
#include "DetourNavMeshQuery.h"
#include "Recast.h"

extern "C" {
#include "npc_recast.h"
}

namespace {

const unsigned char AREA_GROUND = 0;
const unsigned char AREA_LINK = 1;
const unsigned short FLAG_WALK = 1;
const int MAX_POLYS = 4096;

struct Quiet : rcContext {
    Quiet() : rcContext(false) {}
};

void fail(char *error, int size, const char *message) {
    if (error && size > 0) snprintf(error, (size_t)size, "%s", message);
}

// One tile's polygons: Recast's pipeline (Sample_TileMesh's order) on the triangles that reach it.
unsigned char *build_tile(Quiet &ctx, const npc_recast_config &c, const float *verts, int nverts,
                          const std::vector<int> &tris, const float *tbmin, const float *tbmax, int tx, int ty,
                          const npc_recast_links &links, const float *holes, int nholes, int *data_size, char *error,
                          int error_size) {
    rcConfig cfg;
    memset(&cfg, 0, sizeof cfg);
    cfg.cs = c.cell_size;
    cfg.ch = c.cell_height;
    cfg.walkableSlopeAngle = c.max_slope_degrees;
    cfg.walkableHeight = (int)ceilf(c.agent_height / cfg.ch);
    cfg.walkableClimb = (int)floorf(c.agent_climb / cfg.ch);
    cfg.walkableRadius = (int)ceilf(c.agent_radius / cfg.cs);
    cfg.maxEdgeLen = (int)(c.max_edge_length / cfg.cs);
    cfg.maxSimplificationError = c.max_simplification_error;
    cfg.minRegionArea = (int)(c.min_region_size * c.min_region_size);
    cfg.mergeRegionArea = (int)(c.merge_region_size * c.merge_region_size);
    cfg.maxVertsPerPoly = 6;
    cfg.tileSize = c.tile_cells;
    cfg.borderSize = cfg.walkableRadius + 3;
    cfg.width = cfg.tileSize + 2 * cfg.borderSize;
    cfg.height = cfg.tileSize + 2 * cfg.borderSize;
    cfg.detailSampleDist = cfg.cs * 6.0f;
    cfg.detailSampleMaxError = cfg.ch * 1.0f;
    rcVcopy(cfg.bmin, tbmin);
    rcVcopy(cfg.bmax, tbmax);
    cfg.bmin[0] -= cfg.borderSize * cfg.cs;
    cfg.bmin[2] -= cfg.borderSize * cfg.cs;
    cfg.bmax[0] += cfg.borderSize * cfg.cs;
    cfg.bmax[2] += cfg.borderSize * cfg.cs;
    *data_size = 0;
    if (tris.empty()) return 0;

    rcHeightfield *solid = rcAllocHeightfield();
    rcCompactHeightfield *chf = 0;
    rcContourSet *cset = 0;
    rcPolyMesh *pmesh = 0;
    rcPolyMeshDetail *dmesh = 0;
    unsigned char *data = 0;
    const int ntris = (int)tris.size() / 3;
    std::vector<unsigned char> areas((size_t)ntris, 0);
    bool ok = solid && rcCreateHeightfield(&ctx, *solid, cfg.width, cfg.height, cfg.bmin, cfg.bmax, cfg.cs, cfg.ch);
    if (ok) {
        rcMarkWalkableTriangles(&ctx, cfg.walkableSlopeAngle, verts, nverts, tris.data(), ntris, areas.data());
        ok = rcRasterizeTriangles(&ctx, verts, nverts, tris.data(), areas.data(), ntris, *solid, cfg.walkableClimb);
    }
    if (ok) {
        rcFilterLowHangingWalkableObstacles(&ctx, cfg.walkableClimb, *solid);
        if (c.filter_ledge_spans) rcFilterLedgeSpans(&ctx, cfg.walkableHeight, cfg.walkableClimb, *solid);
        rcFilterWalkableLowHeightSpans(&ctx, cfg.walkableHeight, *solid);
        chf = rcAllocCompactHeightfield();
        ok = chf && rcBuildCompactHeightfield(&ctx, cfg.walkableHeight, cfg.walkableClimb, *solid, *chf);
    }
    ok = ok && rcErodeWalkableArea(&ctx, cfg.walkableRadius, *chf);
    for (int i = 0; ok && i < nholes; ++i) {  // blocked places: a hole, as a tile cache's obstacle
        const float *h = holes + 4 * i;
        float base[3] = {h[0], h[1] - 1.5f, h[2]};
        rcMarkCylinderArea(&ctx, base, h[3], 3.0f, RC_NULL_AREA, *chf);
    }
    ok = ok && rcBuildDistanceField(&ctx, *chf);
    ok = ok && rcBuildRegions(&ctx, *chf, cfg.borderSize, cfg.minRegionArea, cfg.mergeRegionArea);
    if (ok) {
        cset = rcAllocContourSet();
        ok = cset && rcBuildContours(&ctx, *chf, cfg.maxSimplificationError, cfg.maxEdgeLen, *cset);
    }
    if (ok && cset->nconts > 0) {
        pmesh = rcAllocPolyMesh();
        ok = pmesh && rcBuildPolyMesh(&ctx, *cset, cfg.maxVertsPerPoly, *pmesh);
        if (ok) {
            dmesh = rcAllocPolyMeshDetail();
            ok = dmesh && rcBuildPolyMeshDetail(&ctx, *pmesh, *chf, cfg.detailSampleDist, cfg.detailSampleMaxError,
                                                *dmesh);
        }
        if (ok && pmesh->nverts >= 0xffff) {
            fail(error, error_size, "a NavMesh tile has too many vertices (over 65535): bake with smaller tiles");
            ok = false;
        }
        if (ok && pmesh->npolys > 0) {
            for (int i = 0; i < pmesh->npolys; ++i) {
                pmesh->areas[i] = AREA_GROUND;
                pmesh->flags[i] = FLAG_WALK;
            }
            dtNavMeshCreateParams p;
            memset(&p, 0, sizeof p);
            p.verts = pmesh->verts;
            p.vertCount = pmesh->nverts;
            p.polys = pmesh->polys;
            p.polyAreas = pmesh->areas;
            p.polyFlags = pmesh->flags;
            p.polyCount = pmesh->npolys;
            p.nvp = pmesh->nvp;
            p.detailMeshes = dmesh->meshes;
            p.detailVerts = dmesh->verts;
            p.detailVertsCount = dmesh->nverts;
            p.detailTris = dmesh->tris;
            p.detailTriCount = dmesh->ntris;
            p.offMeshConVerts = links.verts;
            p.offMeshConRad = links.radii;
            p.offMeshConDir = links.dirs;
            p.offMeshConAreas = links.areas;
            p.offMeshConFlags = links.flags;
            p.offMeshConUserID = links.ids;
            p.offMeshConCount = links.count;
            p.walkableHeight = c.agent_height;
            p.walkableRadius = c.agent_radius;
            p.walkableClimb = c.agent_climb;
            p.tileX = tx;
            p.tileY = ty;
            p.tileLayer = 0;
            rcVcopy(p.bmin, pmesh->bmin);
            rcVcopy(p.bmax, pmesh->bmax);
            p.cs = cfg.cs;
            p.ch = cfg.ch;
            p.buildBvTree = true;
            if (!dtCreateNavMeshData(&p, &data, data_size)) {
                fail(error, error_size, "Detour could not build a NavMesh tile (dtCreateNavMeshData)");
                data = 0;
            }
        }
    } else if (!ok) {
        fail(error, error_size, "Recast could not build a NavMesh tile (out of memory?)");
    }
    rcFreeHeightField(solid);
    rcFreeCompactHeightfield(chf);
    rcFreeContourSet(cset);
    rcFreePolyMesh(pmesh);
    rcFreePolyMeshDetail(dmesh);
    if (!ok) *data_size = -1;
    return data;
}

}  // namespace

struct npc_navmesh {
    dtNavMesh *nav;
    dtNavMeshQuery *query;
    // What the bake was made of, to bake a tile again with holes (blocked places) for one query.
    npc_recast_config config;
    std::vector<float> verts;
    std::vector<std::vector<int> > buckets;
    std::vector<unsigned char *> tiles;  // each tile's baked data (owned here; NULL: no polygons)
    std::vector<int> sizes;
    std::vector<float> link_verts, link_radii;
    std::vector<unsigned char> link_dirs, link_areas;
    std::vector<unsigned short> link_flags;
    std::vector<unsigned int> link_ids;
    npc_recast_links links;
    int tw, th;
    float bmin[3], bmax[3], tcs;
};

extern "C" void npc_recast_free(npc_navmesh *m);

extern "C" int npc_recast_build(const float *verts, int nverts, const int *tris, int ntris,
                                const npc_recast_config *config, const npc_recast_links *links, npc_navmesh **out,
                                char *error, int error_size) {
    if (!verts || !tris || !config || !links || !out || nverts < 3 || ntris < 1) {
        fail(error, error_size, "npc_recast_build: no triangles, or a NULL argument");
        return NPC_RECAST_ERR_ARGUMENT;
    }
    *out = 0;
    const npc_recast_config &c = *config;
    float bmin[3], bmax[3];
    rcCalcBounds(verts, nverts, bmin, bmax);
    int gw = 0, gh = 0;
    rcCalcGridSize(bmin, bmax, c.cell_size, &gw, &gh);
    const int ts = c.tile_cells;
    const int tw = (gw + ts - 1) / ts, th = (gh + ts - 1) / ts;
    const float tcs = ts * c.cell_size;
    dtNavMesh *nav = dtAllocNavMesh();
    dtNavMeshQuery *query = dtAllocNavMeshQuery();
    if (!nav || !query) {
        dtFreeNavMesh(nav);
        dtFreeNavMeshQuery(query);
        fail(error, error_size, "npc_recast_build: out of memory");
        return NPC_RECAST_ERR_INTERNAL;
    }
    dtNavMeshParams params;
    memset(&params, 0, sizeof params);
    rcVcopy(params.orig, bmin);
    params.tileWidth = tcs;
    params.tileHeight = tcs;
    int tile_bits = 1;
    while ((1 << tile_bits) < tw * th) ++tile_bits;
    if (tile_bits > 14) tile_bits = 14;
    params.maxTiles = 1 << tile_bits;
    params.maxPolys = 1 << (22 - tile_bits);
    if (tw * th > params.maxTiles || dtStatusFailed(nav->init(&params))) {
        dtFreeNavMesh(nav);
        dtFreeNavMeshQuery(query);
        fail(error, error_size, "npc_recast_build: the scene needs more NavMesh tiles than Detour's references hold");
        return NPC_RECAST_ERR_ARGUMENT;
    }
    // The triangles each tile needs (its border included), by their bounds.
    const float border = (ceilf(c.agent_radius / c.cell_size) + 3) * c.cell_size;
    std::vector<std::vector<int> > buckets((size_t)tw * th);
    for (int t = 0; t < ntris; ++t) {
        float lo[3], hi[3];
        for (int k = 0; k < 3; ++k) {
            const float *v = verts + 3 * tris[3 * t + k];
            for (int a = 0; a < 3; ++a) {
                lo[a] = k ? fminf(lo[a], v[a]) : v[a];
                hi[a] = k ? fmaxf(hi[a], v[a]) : v[a];
            }
        }
        int x0 = (int)floorf((lo[0] - border - bmin[0]) / tcs), x1 = (int)floorf((hi[0] + border - bmin[0]) / tcs);
        int z0 = (int)floorf((lo[2] - border - bmin[2]) / tcs), z1 = (int)floorf((hi[2] + border - bmin[2]) / tcs);
        for (int z = z0 < 0 ? 0 : z0; z <= z1 && z < th; ++z)
            for (int x = x0 < 0 ? 0 : x0; x <= x1 && x < tw; ++x) {
                std::vector<int> &b = buckets[(size_t)z * tw + x];
                b.push_back(tris[3 * t]);
                b.push_back(tris[3 * t + 1]);
                b.push_back(tris[3 * t + 2]);
            }
    }
    npc_navmesh *m = new (std::nothrow) npc_navmesh;
    if (!m) {
        dtFreeNavMesh(nav);
        dtFreeNavMeshQuery(query);
        fail(error, error_size, "npc_recast_build: out of memory");
        return NPC_RECAST_ERR_INTERNAL;
    }
    m->nav = nav;
    m->query = query;
    m->config = c;
    m->verts.assign(verts, verts + 3 * (size_t)nverts);
    m->buckets.swap(buckets);
    m->tiles.assign((size_t)tw * th, (unsigned char *)0);
    m->sizes.assign((size_t)tw * th, 0);
    const int nl = links->count;
    if (nl > 0) {
        m->link_verts.assign(links->verts, links->verts + 6 * (size_t)nl);
        m->link_radii.assign(links->radii, links->radii + nl);
        m->link_dirs.assign(links->dirs, links->dirs + nl);
        m->link_areas.assign(links->areas, links->areas + nl);
        m->link_flags.assign(links->flags, links->flags + nl);
        m->link_ids.assign(links->ids, links->ids + nl);
    }
    m->links.verts = nl ? m->link_verts.data() : 0;
    m->links.radii = nl ? m->link_radii.data() : 0;
    m->links.dirs = nl ? m->link_dirs.data() : 0;
    m->links.areas = nl ? m->link_areas.data() : 0;
    m->links.flags = nl ? m->link_flags.data() : 0;
    m->links.ids = nl ? m->link_ids.data() : 0;
    m->links.count = nl;
    m->tw = tw;
    m->th = th;
    rcVcopy(m->bmin, bmin);
    rcVcopy(m->bmax, bmax);
    m->tcs = tcs;
    Quiet ctx;
    for (int y = 0; y < th; ++y) {
        for (int x = 0; x < tw; ++x) {
            float tbmin[3] = {bmin[0] + x * tcs, bmin[1], bmin[2] + y * tcs};
            float tbmax[3] = {bmin[0] + (x + 1) * tcs, bmax[1], bmin[2] + (y + 1) * tcs};
            int size = 0;
            unsigned char *data = build_tile(ctx, c, m->verts.data(), nverts, m->buckets[(size_t)y * tw + x], tbmin,
                                             tbmax, x, y, m->links, 0, 0, &size, error, error_size);
            if (size < 0) {
                npc_recast_free(m);
                return NPC_RECAST_ERR_INTERNAL;
            }
            if (!data) continue;
            m->tiles[(size_t)y * tw + x] = data;
            m->sizes[(size_t)y * tw + x] = size;
            if (dtStatusFailed(nav->addTile(data, size, 0, 0, 0))) {  // the data stays ours
                npc_recast_free(m);
                fail(error, error_size, "Detour could not add a NavMesh tile");
                return NPC_RECAST_ERR_INTERNAL;
            }
        }
    }
    if (dtStatusFailed(query->init(nav, 65535))) {
        npc_recast_free(m);
        fail(error, error_size, "Detour could not start a NavMesh query");
        return NPC_RECAST_ERR_INTERNAL;
    }
    *out = m;
    return NPC_RECAST_OK;
}

extern "C" void npc_recast_free(npc_navmesh *m) {
    if (!m) return;
    dtFreeNavMeshQuery(m->query);
    dtFreeNavMesh(m->nav);  // tiles added without DT_TILE_FREE_DATA: their data is freed below
    for (size_t i = 0; i < m->tiles.size(); ++i) dtFree(m->tiles[i]);
    delete m;
}

namespace {

// Put tile (x, y)'s data in the NavMesh: `data` (NULL: none), freed by Detour when `owned`.
bool put_tile(npc_navmesh *m, int x, int y, unsigned char *data, int size, bool owned) {
    dtTileRef ref = m->nav->getTileRefAt(x, y, 0);
    if (ref) m->nav->removeTile(ref, 0, 0);
    if (!data) return true;
    return !dtStatusFailed(m->nav->addTile(data, size, owned ? DT_TILE_FREE_DATA : 0, 0, 0));
}

}  // namespace

extern "C" int npc_recast_polygons(npc_navmesh *m) {
    if (!m) return -1;
    int n = 0;
    const dtNavMesh *nav = m->nav;
    for (int i = 0; i < nav->getMaxTiles(); ++i) {
        const dtMeshTile *t = nav->getTile(i);
        if (t && t->header) n += t->header->polyCount;
    }
    return n;
}

extern "C" int npc_recast_dump(npc_navmesh *m, float *verts, int *counts, int max) {
    if (!m || !verts || !counts) return -1;
    int n = 0;
    const dtNavMesh *nav = m->nav;
    for (int i = 0; i < nav->getMaxTiles(); ++i) {
        const dtMeshTile *t = nav->getTile(i);
        if (!t || !t->header) continue;
        for (int p = 0; p < t->header->polyCount; ++p) {
            const dtPoly *poly = &t->polys[p];
            if (poly->getType() == DT_POLYTYPE_OFFMESH_CONNECTION) continue;
            if (n >= max) return n;
            counts[n] = poly->vertCount;
            for (int k = 0; k < poly->vertCount && k < 6; ++k) dtVcopy(verts + 18 * n + 3 * k, &t->verts[poly->verts[k] * 3]);
            ++n;
        }
    }
    return n;
}

namespace {

// The straight path through the corridor polys[0..n) from a to b, appended to the route (walk links).
int append_straight(dtNavMeshQuery *q, const float *a, const float *b, const dtPolyRef *polys, int n, float *pts,
                    int *kinds, int *count, int max) {
    float straight[3 * 256];
    unsigned char flags[256];
    dtPolyRef refs[256];
    int ns = 0;
    if (n <= 0) return 0;
    if (dtStatusFailed(q->findStraightPath(a, b, polys, n, straight, flags, refs, &ns, 256))) return -1;
    for (int k = 0; k < ns; ++k) {
        const float *p = straight + 3 * k;
        if (*count > 0) {
            const float *last = pts + 3 * (*count - 1);
            if (dtVdistSqr(p, last) < 1e-6f) continue;  // the link's end again
        }
        if (*count >= max) return -2;
        dtVcopy(pts + 3 * *count, p);
        kinds[(*count)++] = 0;
    }
    return 0;
}

}  // namespace

namespace {

// The route's points from the polygon path polys[0..npolys) from s to e.
int path_points(npc_navmesh *m, dtNavMeshQuery *q, const float *s, const float *e, const dtPolyRef *polys,
                int npolys, float *pts, int *kinds, int max, int *count, char *error, int error_size) {
    // The links are read from the polygon path (Detour's straight path drops the flag of a link
    // that starts where the previous one ended): each stretch of ground polygons is pulled straight,
    // each off-mesh connection appended with its kind (the connection's user id).
    const float *from = s;
    float link_a[3], link_b[3], here[3];
    int begin = 0;
    for (int i = 0; i < npolys; ++i) {
        const dtMeshTile *tile = 0;
        const dtPoly *poly = 0;
        if (dtStatusFailed(m->nav->getTileAndPolyByRef(polys[i], &tile, &poly))) {
            fail(error, error_size, "Detour gave a path through an unknown polygon");
            return NPC_RECAST_ERR_INTERNAL;
        }
        if (poly->getType() != DT_POLYTYPE_OFFMESH_CONNECTION) continue;
        const dtOffMeshConnection *con = m->nav->getOffMeshConnectionByRef(polys[i]);
        dtPolyRef prev = i > 0 ? polys[i - 1] : 0;
        if (!con || dtStatusFailed(m->nav->getOffMeshConnectionPolyEndPoints(prev, polys[i], link_a, link_b))) {
            fail(error, error_size, "Detour could not read an off-mesh connection of the path");
            return NPC_RECAST_ERR_INTERNAL;
        }
        int rc = append_straight(q, from, link_a, polys + begin, i - begin, pts, kinds, count, max);
        if (rc == 0 && *count == 0 && max > 0) {  // the path starts on the link
            dtVcopy(pts, from);
            kinds[(*count)++] = 0;
        }
        if (rc == 0) {
            if (*count >= max) rc = -2;
            else {
                dtVcopy(pts + 3 * *count, link_b);
                kinds[(*count)++] = (int)con->userId;
            }
        }
        if (rc < 0) {
            fail(error, error_size, rc == -2 ? "the path has more corners than the buffer holds" : "Detour could not pull the path straight");
            return rc == -2 ? NPC_RECAST_ERR_ARGUMENT : NPC_RECAST_ERR_INTERNAL;
        }
        dtVcopy(here, link_b);
        from = here;
        begin = i + 1;
    }
    int rc = append_straight(q, from, e, polys + begin, npolys - begin, pts, kinds, count, max);
    if (rc == 0 && begin >= npolys) {  // the path ends with a link: its end is the goal's polygon
        if (*count < max && dtVdistSqr(pts + 3 * (*count - 1), e) > 1e-6f) {
            dtVcopy(pts + 3 * *count, e);
            kinds[(*count)++] = 0;
        }
    }
    if (rc < 0) {
        fail(error, error_size, rc == -2 ? "the path has more corners than the buffer holds" : "Detour could not pull the path straight");
        return rc == -2 ? NPC_RECAST_ERR_ARGUMENT : NPC_RECAST_ERR_INTERNAL;
    }
    return NPC_RECAST_OK;
}

}  // namespace

extern "C" int npc_recast_path(npc_navmesh *m, const float *start, const float *end, const float *extents,
                               const float *avoid, int navoid, float *pts, int *kinds, int max, int *count,
                               char *error, int error_size) {
    if (!m || !start || !end || !extents || !pts || !kinds || !count || max < 2 || navoid < 0 || (navoid && !avoid)) {
        fail(error, error_size, "npc_recast_path: a NULL argument or no room for the path");
        return NPC_RECAST_ERR_ARGUMENT;
    }
    *count = 0;
    dtNavMeshQuery *q = m->query;
    dtQueryFilter filter;
    filter.setIncludeFlags(0xffff);
    filter.setExcludeFlags(0);
    filter.setAreaCost(AREA_GROUND, 1.0f);
    filter.setAreaCost(AREA_LINK, 1.0f);
    dtPolyRef sref = 0, eref = 0;
    float s[3], e[3];
    q->findNearestPoly(start, extents, &filter, &sref, s);
    q->findNearestPoly(end, extents, &filter, &eref, e);
    if (!sref || !eref) {
        fail(error, error_size, !sref ? "no NavMesh polygon near the start" : "no NavMesh polygon near the goal");
        return NPC_RECAST_NO_PATH;
    }
    // The blocked places become holes: each tile they touch is baked again with them marked
    // unwalkable (as a tile cache's obstacles), for this query; then the tiles are put back.
    std::vector<int> touched;
    if (navoid > 0) {
        Quiet ctx;
        for (int y = 0; y < m->th; ++y)
            for (int x = 0; x < m->tw; ++x) {
                float lo[2] = {m->bmin[0] + x * m->tcs, m->bmin[2] + y * m->tcs};
                bool hit = false;
                for (int i = 0; i < navoid && !hit; ++i) {
                    const float *a = avoid + 4 * i;
                    float dx = fmaxf(fmaxf(lo[0] - a[0], 0.0f), a[0] - (lo[0] + m->tcs));
                    float dz = fmaxf(fmaxf(lo[1] - a[2], 0.0f), a[2] - (lo[1] + m->tcs));
                    hit = dx * dx + dz * dz <= a[3] * a[3];
                }
                if (!hit) continue;
                float tbmin[3] = {lo[0], m->bmin[1], lo[1]};
                float tbmax[3] = {lo[0] + m->tcs, m->bmax[1], lo[1] + m->tcs};
                int size = 0;
                unsigned char *data = build_tile(ctx, m->config, m->verts.data(), (int)(m->verts.size() / 3),
                                                 m->buckets[(size_t)y * m->tw + x], tbmin, tbmax, x, y, m->links,
                                                 avoid, navoid, &size, error, error_size);
                if (size < 0) break;
                put_tile(m, x, y, data, size, true);
                touched.push_back(y * m->tw + x);
            }
        q->findNearestPoly(start, extents, &filter, &sref, s);
        q->findNearestPoly(end, extents, &filter, &eref, e);
    }
    dtPolyRef polys[MAX_POLYS];
    int npolys = 0;
    dtStatus status = sref && eref ? q->findPath(sref, eref, s, e, &filter, polys, &npolys, MAX_POLYS) : DT_FAILURE;
    bool whole = !dtStatusFailed(status) && npolys > 0 && polys[npolys - 1] == eref;
    int rc = whole ? path_points(m, q, s, e, polys, npolys, pts, kinds, max, count, error, error_size) : NPC_RECAST_NO_PATH;
    for (size_t k = 0; k < touched.size(); ++k) {  // the tiles as baked
        int x = touched[k] % m->tw, y = touched[k] / m->tw;
        put_tile(m, x, y, m->tiles[(size_t)touched[k]], m->sizes[(size_t)touched[k]], false);
    }
    if (!whole) fail(error, error_size, "Detour found no path, or only part of one: the goal is cut off");
    return rc;
}
