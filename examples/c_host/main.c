/* A native host for npc-sdk: loads a policy, drives N NPCs for M frames on synthetic sensors, and
 * prints every NPC's output each frame as CSV (frame,id,command,decided,x,y,z,yaw,anim_state). A crate
 * the route does not know stands at x = 4.2 before the NPCs; one stalled there is blocked on its route
 * (npc_output.blocked), and the host gives it a route around the crate.
 *
 *   make CAPI=../../build/capi && . ../../build/capi/npc_sdk_env.sh && ./c_host ../../npc_sdk/policies/guided.onnx 4 120
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "npc_sdk.h"

static int check(int code, const char *what) {
    if (code != NPC_OK) {
        fprintf(stderr, "%s failed (%d): %s\n", what, code, npc_last_error());
        exit(1);
    }
    return code;
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: %s POLICY.onnx NPCS FRAMES\n", argv[0]);
        return 2;
    }
    int n = atoi(argv[2]), frames = atoi(argv[3]);
    /* NULL means the embedded Python could not start (its error is on stderr): then every other call
       would return 0 without doing anything, so check this first. */
    if (npc_version() == NULL) {
        fprintf(stderr, "npc-sdk could not start its Python runtime; source npc_sdk_env.sh\n");
        return 5;
    }
    fprintf(stderr, "npc-sdk %s, contract %s\n", npc_version(), npc_contract_version());

    npc_group *group = NULL;
    check(npc_group_create(argv[1], 1, 0, &group), "npc_group_create");
    int32_t *ids = calloc(n, sizeof *ids);
    npc_sensors *sensors = calloc(n, sizeof *sensors);
    npc_output *out = calloc(n, sizeof *out);
    uint8_t *images = calloc((size_t)n * NPC_IMAGE_SIZE * NPC_IMAGE_SIZE, 1);
    int guided = 1;
    for (int i = 0; i < n; i++) {
        check(npc_add(group, 2.0 + i, 3.0, 0.0, 0.3 * i, 8.0, 5.0 + i, 0.0, &ids[i]), "npc_add");
        sensors[i].x = 2.0 + i;
        sensors[i].y = 3.0;
        /* A route-guided policy follows the host's NavMesh path: here a corner, then a step up. */
        const double route[9] = {2.0 + i, 3.0, 0.0, 5.0, 3.0, 0.0, 8.0, 5.0 + i, 0.2};
        const int32_t kinds[3] = {NPC_LINK_WALK, NPC_LINK_WALK, NPC_LINK_STEP_UP};
        int code = npc_set_route(group, ids[i], 3, route, kinds);
        if (code == NPC_ERR_CONTRACT && i == 0) {
            fprintf(stderr, "no route guidance: %s\n", npc_last_error());
            guided = 0;
        } else if (guided) {
            check(code, "npc_set_route");
        }
    }
    const double dt = 1.0 / 60.0;
    printf("frame,id,command,decided,x,y,z,yaw,anim_state\n");
    for (int f = 0; f < frames; f++) {
        for (int i = 0; i < n; i++) { /* cast rays only for the NPCs that decide this frame */
            int32_t due = 0;
            check(npc_deciding(group, ids[i], &due), "npc_deciding");
            uint8_t *img = images + (size_t)i * NPC_IMAGE_SIZE * NPC_IMAGE_SIZE;
            for (int p = 0; p < NPC_IMAGE_SIZE * NPC_IMAGE_SIZE; p++) /* a synthetic view: ground below, */
                img[p] = p < 450 ? (uint8_t)((p / 30 + f / 6 + i) % 3 == 0 ? 2 : 0) : 1; /* stripes above */
            sensors[i].support_height = 0.0;
            sensors[i].visual = due ? img : NULL;
        }
        check(npc_update(group, dt, n, ids, sensors, out), "npc_update");
        for (int i = 0; i < n; i++) { /* the host's "physics": move by the velocity; one crate */
            sensors[i].x = out[i].x;
            sensors[i].y = out[i].y;
            sensors[i].z = out[i].z;
            if (sensors[i].x > 4.2 && fabs(sensors[i].y - 3.0) < 1.0) { /* a crate the route does not know */
                sensors[i].x = 4.2;
                sensors[i].touch_wall = 1;
            }
            if (guided && out[i].decided && out[i].blocked) { /* stalled on its route: plan around it */
                const double *where = out[i].blocked_at;
                const double detour[9] = {sensors[i].x, sensors[i].y, sensors[i].z, sensors[i].x, 5.0, 0.0, 8.0, 5.0 + i, 0.2};
                const int32_t kinds[3] = {NPC_LINK_WALK, NPC_LINK_WALK, NPC_LINK_STEP_UP};
                fprintf(stderr, "frame %d: NPC %d blocked at (%.3f, %.3f, %.3f): a route around it\n", f, ids[i],
                        where[0], where[1], where[2]);
                check(npc_set_route(group, ids[i], 3, detour, kinds), "npc_set_route");
            }
            printf("%d,%d,%d,%d,%.9f,%.9f,%.9f,%.9f,%d\n", f, out[i].id, out[i].command, out[i].decided, out[i].x,
                   out[i].y, out[i].z, out[i].yaw, out[i].anim_state);
        }
    }
    if (guided) {
        for (int i = 0; i < n; i++) /* route status: in the outputs, as of the last decision */
            fprintf(stderr, "route of NPC %d: off_route %d, progress %.6f m\n", out[i].id, out[i].off_route,
                    out[i].route_progress);
        const double bad[6] = {0.0, 0.0, 0.0, NAN, 1.0, 0.0};
        if (npc_set_route(group, ids[0], 2, bad, NULL) != NPC_ERR_RANGE) return 13;
        fprintf(stderr, "bad route rejected: %s\n", npc_last_error());
        if (npc_set_route(group, ids[0], 1, bad, NULL) != NPC_ERR_ARGUMENT) return 14;
    }
    /* Bad calls return an error code and a message, and never crash. */
    if (npc_update(group, -1.0, n, ids, sensors, out) != NPC_ERR_RANGE) return 3;
    fprintf(stderr, "bad dt rejected: %s\n", npc_last_error());
    int32_t dummy = 0;
    if (npc_add(NULL, 0, 0, 0, 0, 1, 1, 0, &dummy) != NPC_ERR_ARGUMENT) return 6;
    if (npc_add(group, 0, 0, 0, 0, 1, 1, 0, NULL) != NPC_ERR_ARGUMENT) return 7;
    if (npc_decision_due(group, NULL) != NPC_ERR_ARGUMENT) return 8;
    if (npc_remove(group, 999) != NPC_ERR_ARGUMENT) return 9;
    if (npc_update(group, dt, n + 1, ids, sensors, out) != NPC_ERR_ARGUMENT) return 10; /* wrong size */
    if (npc_update(group, dt, n, ids, NULL, out) != NPC_ERR_ARGUMENT) return 11;
    if (npc_group_create("/no/such/policy.onnx", 1, 0, &group) != NPC_ERR_IO) return 12;
    fprintf(stderr, "NULL pointers, unknown ids and wrong sizes rejected\n");
    check(npc_group_destroy(group), "npc_group_destroy");
    if (npc_group_destroy(group) != NPC_ERR_ARGUMENT) return 4;
    free(ids);
    free(sensors);
    free(out);
    free(images);
    return 0;
}
