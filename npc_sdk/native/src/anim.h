/* The animation graph (spec/anim_graph.md) and its player, as npc_sdk/anim_graph/player.py plays it.
 * Internal to libnpc_runtime. */
#ifndef NPC_ANIM_H
#define NPC_ANIM_H

#include <stddef.h>

#include "json.h"

#define ANIM_TIME_EPSILON 1e-9 /* player.TIME_EPSILON */
#define ANIM_VZ_EPSILON 1e-3   /* document.VZ_EPSILON */
#define ANIM_MAX_LOOP_EVENTS 64 /* events of one looping state */
#define ANIM_MIN_EVENT_DURATION 1e-3 /* document.MIN_EVENT_DURATION */

typedef struct {
    int name; /* id in anim_graph.event_names */
    double time;
} anim_event;

typedef struct {
    char *name, *clip;
    double duration, locomotion;
    int loop, interruptible;
    int first_event, event_count; /* into anim_graph.events, sorted by time */
} anim_state;

typedef struct {
    int target;
    int has_commands;
    unsigned commands; /* bit code + 1 for each command code -1..5 */
    int grounded;      /* -1 not tested */
    int vz_sign;       /* -2 not tested, else -1, 0, 1 */
    double min_time;
    int finished;      /* -1 not tested */
    double blend;
} anim_transition;

typedef struct {
    anim_state *states;
    int state_count;
    anim_event *events;
    int event_total;
    char **event_names; /* unique names, in order of first appearance */
    int event_name_count;
    anim_transition *transitions;
    int transition_count;
    int *outgoing;       /* per state, the transitions that may leave it, in document order */
    int *outgoing_start; /* state_count + 1 offsets into outgoing */
    int initial;
} anim_graph;

typedef struct {
    const anim_graph *graph;
    int state;
    double time;
    int first_tick;
    double blend;
    int previous; /* -1 none */
} anim_player;

/* Compile the anim-graph document `doc` found at JSON path `path`. Returns 0, or -1 with the reason. */
int anim_graph_load(const json_value *doc, const char *path, anim_graph *graph, char *error, size_t error_size);
void anim_graph_free(anim_graph *graph);
int anim_graph_event_id(const anim_graph *graph, const char *name); /* -1 when no event has it */

void anim_player_reset(anim_player *player, const anim_graph *graph);
/* One tick: at most one transition, then the clock advances by dt. Fired events go to `events` (at
 * most `capacity`, in time order); returns how many fired in all. `watch` >= 0: *seen is set to 1
 * when an event with that id fires. */
int anim_player_update(anim_player *player, int command, int grounded, double vz, double dt, int *events,
                       int capacity, int watch, int *seen);
double anim_player_normalized_time(const anim_player *player);
double anim_player_blend_weight(const anim_player *player);

#endif
