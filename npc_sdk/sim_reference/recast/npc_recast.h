/* npc-sdk's plain C interface over Recast/Detour (npc_recast.cpp): bake a NavMesh, query paths with
 * the kind of each off-mesh link. Coordinates are Recast's (x, y up, z). */
#ifndef NPC_RECAST_H
#define NPC_RECAST_H

#define NPC_RECAST_OK 0
#define NPC_RECAST_ERR_ARGUMENT 1
#define NPC_RECAST_NO_PATH 2
#define NPC_RECAST_ERR_INTERNAL 5

typedef struct npc_navmesh npc_navmesh;

typedef struct {
    float cell_size, cell_height;  /* voxel size (m) */
    float agent_height, agent_radius, agent_climb, max_slope_degrees;
    float max_edge_length, max_simplification_error, min_region_size, merge_region_size;
    int tile_cells;  /* tile width in cells */
    int filter_ledge_spans;  /* Recast's ledge filter: it also drops stairs steeper than a climb per cell */
} npc_recast_config;

typedef struct {
    const float *verts;           /* 6 per link: start, end */
    const float *radii;           /* 1 per link */
    const unsigned char *dirs;    /* 0: one way, 1: both */
    const unsigned char *areas;   /* area id per link */
    const unsigned short *flags;  /* polygon flags per link */
    const unsigned int *ids;      /* user id per link: the link's kind */
    int count;
} npc_recast_links;

int npc_recast_build(const float *verts, int nverts, const int *tris, int ntris, const npc_recast_config *config,
                     const npc_recast_links *links, npc_navmesh **out, char *error, int error_size);
void npc_recast_free(npc_navmesh *mesh);
int npc_recast_polygons(npc_navmesh *mesh);
/* The ground polygons (not the links): up to `max`, 6 vertices (18 floats) and a count each. */
int npc_recast_dump(npc_navmesh *mesh, float *verts, int *counts, int max);
/* The path from start to goal (found within `extents` of each) as route points, each with the kind of
   the link into it (0 walk, or an off-mesh link's user id); `avoid`: navoid discs (x, y, z, radius)
   the NavMesh is cut open at for this query (the tiles they touch baked again without them). */
int npc_recast_path(npc_navmesh *mesh, const float *start, const float *end, const float *extents,
                    const float *avoid, int navoid, float *points, int *kinds, int max, int *count, char *error,
                    int error_size);

#endif
