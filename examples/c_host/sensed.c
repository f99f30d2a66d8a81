/* A native host that leaves the sensing to npc-sdk: it loads a policy and a level file (`npc-sdk scene
 * level SCENE -o level.npclevel`), binds the group to the level, gives the dynamic boxes once, and then
 * per frame only the NPCs' positions (here its "physics" is the controller's own pose: a real engine
 * moves its character bodies and reports where they ended). The core casts each deciding NPC's image
 * and reads every support height itself. Prints every NPC's output each frame as CSV
 * (frame,id,command,decided,x,y,z,yaw,anim_state).
 *
 * TASKS is a text file: one NPC a line, `npc x y z yaw goal_x goal_y goal_z`, and boxes the rays see and
 * the feet stand on, `box x0 y0 z0 x1 y1 z1 code`.
 *
 *   make sensed CAPI=../../build/capi && . ../../build/capi/npc_sdk_env.sh
 *   ./sensed ../../npc_sdk/policies/guided.onnx level.npclevel tasks.txt 600
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "npc_runtime.h"

#define MAX_NPCS 4096
#define MAX_BOXES 4096

static void check(int code, const char *what) {
    if (code != NPC_OK) {
        fprintf(stderr, "%s failed (%d): %s\n", what, code, npc_last_error());
        exit(1);
    }
}

int main(int argc, char **argv) {
    static double boxes[7 * MAX_BOXES];
    static int32_t ids[MAX_NPCS];
    static npc_body bodies[MAX_NPCS];
    static npc_output out[MAX_NPCS];
    char word[16];
    int n = 0, nb = 0, frames, f, i;
    npc_group *group = NULL;
    npc_level *level = NULL;
    FILE *tasks;
    if (argc < 5) {
        fprintf(stderr, "usage: %s POLICY.onnx LEVEL.npclevel TASKS.txt FRAMES\n", argv[0]);
        return 2;
    }
    frames = atoi(argv[4]);
    check(npc_group_create(argv[1], 1, 0, &group), "npc_group_create");
    check(npc_level_load(argv[2], &level), "npc_level_load");
    check(npc_group_set_level(group, level), "npc_group_set_level");
    if (!(tasks = fopen(argv[3], "r"))) {
        fprintf(stderr, "cannot read %s\n", argv[3]);
        return 3;
    }
    while (fscanf(tasks, "%15s", word) == 1) {
        double v[7];
        int k, got = 0;
        for (k = 0; k < 7; k++) got += fscanf(tasks, "%lf", &v[k]);
        if (got != 7 || (strcmp(word, "npc") != 0 && strcmp(word, "box") != 0)) {
            fprintf(stderr, "%s: a line is not `npc` or `box` with 7 numbers\n", argv[3]);
            return 3;
        }
        if (word[0] == 'n' && n < MAX_NPCS) {
            check(npc_add(group, v[0], v[1], v[2], v[3], v[4], v[5], v[6], &ids[n]), "npc_add");
            bodies[n].x = v[0], bodies[n].y = v[1];
            n++;
        } else if (word[0] == 'b' && nb < MAX_BOXES) {
            memcpy(boxes + 7 * nb++, v, sizeof v);
        }
    }
    fclose(tasks);
    check(npc_set_boxes(group, nb, boxes), "npc_set_boxes");
    fprintf(stderr, "npc-sdk %s: %d NPCs, %d boxes, sensed in %s\n", npc_version(), n, nb, argv[2]);
    printf("frame,id,command,decided,x,y,z,yaw,anim_state\n");
    for (f = 0; f < frames; f++) {
        check(npc_update_sensed(group, 1.0 / 60.0, n, ids, bodies, out), "npc_update_sensed");
        for (i = 0; i < n; i++) {
            bodies[i].x = out[i].x, bodies[i].y = out[i].y; /* the host's physics would move the body here */
            printf("%d,%d,%d,%d,%.9f,%.9f,%.9f,%.9f,%d\n", f, out[i].id, out[i].command, out[i].decided, out[i].x,
                   out[i].y, out[i].z, out[i].yaw, out[i].anim_state);
        }
    }
    /* Bad calls return an error and change nothing. */
    if (npc_update_sensed(group, 1.0 / 60.0, n + 1, ids, bodies, out) != NPC_ERR_ARGUMENT) return 4;
    check(npc_group_set_level(group, NULL), "npc_group_set_level");
    if (npc_update_sensed(group, 1.0 / 60.0, n, ids, bodies, out) != NPC_ERR_ARGUMENT) return 5;
    fprintf(stderr, "unbound: %s\n", npc_last_error());
    if (npc_level_load("/no/such.npclevel", &level) != NPC_ERR_IO) return 6;
    check(npc_group_destroy(group), "npc_group_destroy");
    check(npc_level_destroy(level), "npc_level_destroy");
    return 0;
}
