/* Conformance driver, built under ASan and UBSan by `make sanitize`:
 *   conformance CONTRACT.json SCRIPT
 * SCRIPT lines: "step COMMAND SUPPORT DT", "reset X Y Z YAW", "sync X Y" or "sync X Y VX VY",
 * and "bad" (calls with bad arguments, each must fail and change nothing).
 * Every line prints the controller's state ("time x y z yaw vx vy vz yaw_rate grounded accepted
 * anim_state anim_time blend_weight ticks event_count" with %.17g) or, for a refused call, "error CODE". */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "json.h"
#include "npc_runtime.h"

static void print_state(const npc_controller_state *s) {
    printf("%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %d %d %d %.17g %.17g %d %d\n", s->time, s->x, s->y,
           s->z, s->yaw, s->vx, s->vy, s->vz, s->yaw_rate, s->grounded, s->accepted_command, s->anim_state, s->anim_time,
           s->blend_weight, s->ticks, s->event_count);
}

int main(int argc, char **argv) {
    char line[256], op[16];
    size_t length = 0;
    char *text;
    FILE *script;
    npc_controller *ctl = NULL;
    npc_controller_state s, before, after;
    int rc;
    if (argc != 3) {
        fprintf(stderr, "usage: conformance CONTRACT.json SCRIPT\n");
        return 2;
    }
    if (!(text = json_read_file(argv[1], &length))) {
        fprintf(stderr, "%s: cannot read\n", argv[1]);
        return 2;
    }
    rc = npc_controller_create(text, length, &ctl);
    free(text);
    if (rc != NPC_OK) {
        printf("create error %d %s\n", rc, npc_last_error());
        return 0;
    }
    if (!(script = fopen(argv[2], "r"))) {
        npc_controller_destroy(ctl);
        return 2;
    }
    while (fgets(line, sizeof line, script)) {
        double a = 0, b = 0, c = 0, d = 0;
        int n = sscanf(line, "%15s %lf %lf %lf %lf", op, &a, &b, &c, &d);
        if (n < 1) continue;
        if (strcmp(op, "step") == 0 && n == 4) {
            rc = npc_controller_step(ctl, (int)a, b, c, &s);
        } else if (strcmp(op, "reset") == 0 && n == 5) {
            rc = npc_controller_reset(ctl, a, b, c, d, &s);
        } else if (strcmp(op, "sync") == 0 && (n == 3 || n == 5)) {
            double v[2] = {c, d};
            rc = npc_controller_sync_planar(ctl, a, b, n == 5 ? v : NULL);
            npc_controller_state_get(ctl, &s);
        } else if (strcmp(op, "bad") == 0) {
            double nan_v[2] = {NAN, 0.0};
            memset(&before, 0, sizeof before);
            memset(&after, 0, sizeof after);
            npc_controller_state_get(ctl, &before);
            if (npc_controller_step(ctl, 6, 0.0, 0.1, NULL) != NPC_ERR_RANGE ||
                npc_controller_step(ctl, -2, 0.0, 0.1, NULL) != NPC_ERR_RANGE ||
                npc_controller_step(ctl, 0, NAN, 0.1, NULL) != NPC_ERR_RANGE ||
                npc_controller_step(ctl, 0, 0.0, 0.0, NULL) != NPC_ERR_RANGE ||
                npc_controller_step(ctl, 0, 0.0, 1.5, NULL) != NPC_ERR_RANGE ||
                npc_controller_step(ctl, 0, 0.0, INFINITY, NULL) != NPC_ERR_RANGE ||
                npc_controller_reset(ctl, 0.0, NAN, 0.0, 0.0, NULL) != NPC_ERR_RANGE ||
                npc_controller_sync_planar(ctl, INFINITY, 0.0, NULL) != NPC_ERR_RANGE ||
                npc_controller_sync_planar(ctl, 0.0, 0.0, nan_v) != NPC_ERR_RANGE ||
                npc_controller_step(NULL, 0, 0.0, 0.1, NULL) != NPC_ERR_ARGUMENT ||
                npc_controller_state_get(ctl, NULL) != NPC_ERR_ARGUMENT) {
                printf("bad call accepted\n");
                break;
            }
            npc_controller_state_get(ctl, &after);
            printf(memcmp(&before, &after, sizeof before) == 0 ? "unchanged\n" : "changed\n");
            continue;
        } else {
            printf("script error: %s", line);
            break;
        }
        if (rc != NPC_OK)
            printf("error %d\n", rc);
        else
            print_state(&s);
    }
    fclose(script);
    npc_controller_destroy(ctl);
    return 0;
}
