/* Group driver, built under ASan and UBSan by `make sanitize`:  group_driver CONTRACT.json FRAMES
 * A hosted group with a fixed policy (probabilities from the inputs' sums, so they depend on every
 * input value) runs NPCs that join (one with its route), take routes, are reset, have their phases
 * moved, meet walls (velocity sensor), leave and are refused bad calls; it prints one line per frame
 * (the commands, the first NPC's pose, its clip and events) and "refused N" for the bad calls. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define NPC_NO_DEPRECATION_WARNINGS /* it still checks the deprecated route polls refuse bad ids */
#include "npc_runtime.h"

static int frames_t = 4, linear_f = 35;

static int policy(void *user, int32_t n, const float *visual, const float *linear, float *probs) {
    int i, k;
    (void)user;
    for (i = 0; i < n; i++) {
        double v = 0.0, l = 0.0;
        for (k = 0; k < frames_t * 900; k++) v += visual[(size_t)i * (size_t)frames_t * 900 + (size_t)k];
        for (k = 0; k < frames_t * linear_f; k++) l += linear[(size_t)i * (size_t)(frames_t * linear_f) + (size_t)k];
        for (k = 0; k < 6; k++) probs[6 * i + k] = (float)(1.0 + fabs(sin(v * (k + 1) + l)));
    }
    return 0;
}

int main(int argc, char **argv) {
    npc_group *g = NULL;
    int32_t ids[8], n = 0, frame, frames, due, k, refused = 0, off;
    npc_sensors sensors[8];
    const char *name = NULL;
    npc_output out[8];
    uint8_t image[900];
    double progress, route[12] = {0, 0, 0, 5, 0, 0, 5, 5, 0.5, 10, 5, 0.5};
    int32_t kinds[4] = {0, 0, 2, 0};
    memset(sensors, 0, sizeof sensors); /* hosts zero their sensors: has_velocity 0 */
    if (argc != 3) return 2;
    frames = atoi(argv[2]);
    if (npc_group_create_hosted(argv[1], policy, NULL, 0, 42, &g) != NPC_OK) {
        printf("create: %s\n", npc_last_error());
        return 1;
    }
    for (k = 0; k < 900; k++) image[k] = (uint8_t)(k % 9);
    for (k = 0; k < 4; k++) npc_add(g, 1.0 * k, 0.0, 0.0, 0.1 * k, 10.0, 5.0, 0.5, &ids[n++]);
    npc_set_route(g, ids[1], 4, route, kinds);
    for (frame = 0; frame < frames; frame++) {
        if (frame == frames / 3) { /* one leaves, one joins */
            npc_remove(g, ids[0]);
            memmove(ids, ids + 1, (size_t)(n - 1) * sizeof ids[0]);
            n--;
            npc_add_with_route(g, 2.0, 2.0, 0.0, 1.0, 8.0, 8.0, 0.0, 4, route, kinds, &ids[n++]);
            npc_set_phase(g, ids[0], 0.05);
        }
        if (frame == frames / 2) npc_reset(g, ids[1], 3.0, 1.0, 0.0, -0.5, 9.0, 2.0, 0.0);
        for (k = 0; k < n; k++) {
            npc_deciding(g, ids[k], &due);
            sensors[k].x = 0.01 * frame + k;
            sensors[k].y = 0.02 * frame;
            sensors[k].z = 0.0;
            sensors[k].support_height = 0.0;
            sensors[k].touch_wall = frame % 7 == 0;
            sensors[k].visual = due ? image : NULL;
            sensors[k].has_velocity = frame % 5 == 0;
            sensors[k].vx = 0.1 * k;
            sensors[k].vy = 0.0;
        }
        if (npc_update(g, 1.0 / 60.0, n, ids, sensors, out) != NPC_OK) {
            printf("update: %s\n", npc_last_error());
            return 1;
        }
        printf("%d", frame);
        for (k = 0; k < n; k++) printf(" %d", (int)out[k].command);
        printf(" %.17g %.17g %.17g", out[0].x, out[0].y, out[0].yaw);
        if (npc_clip_name(g, out[0].anim_state, &name) == NPC_OK) printf(" %s", name);
        for (k = 0; k < out[0].event_count && k < NPC_MAX_EVENTS; k++)
            if (npc_event_name(g, out[0].events[k], &name) == NPC_OK) printf(" %s", name);
        printf("\n");
    }
    /* bad calls: each refused */
    sensors[0].visual = NULL;
    refused += npc_update(g, 0.0, n, ids, sensors, out) == NPC_ERR_RANGE;
    refused += npc_update(g, 1.0 / 60, n + 1, ids, sensors, out) == NPC_ERR_ARGUMENT;
    refused += npc_update(NULL, 1.0 / 60, n, ids, sensors, out) == NPC_ERR_ARGUMENT;
    refused += npc_add(g, NAN, 0, 0, 0, 0, 0, 0, &ids[7]) == NPC_ERR_RANGE;
    refused += npc_set_route(g, ids[0], 1, route, NULL) == NPC_ERR_ARGUMENT;
    refused += npc_route_status(g, 999, &off, &progress) == NPC_ERR_ARGUMENT;
    refused += npc_remove(g, -1) == NPC_ERR_ARGUMENT;
    refused += npc_state_name(g, 99, &name) == NPC_ERR_RANGE;
    refused += npc_set_phase(g, ids[0], 1.0) == NPC_ERR_RANGE;
    refused += npc_reset(g, ids[0], 0, 0, NAN, 0, 0, 0, 0) == NPC_ERR_RANGE;
    sensors[0].visual = image;
    sensors[0].has_velocity = 1;
    sensors[0].vx = NAN;
    refused += npc_update(g, 1.0 / 60, n, ids, sensors, out) == NPC_ERR_RANGE;
    refused += npc_add_with_route(g, 0, 0, 0, 0, 1, 1, 0, 1, route, NULL, &ids[7]) == NPC_ERR_ARGUMENT;
    printf("refused %d\n", (int)refused);
    npc_group_destroy(g);
    return 0;
}
