/* Reading a parsed contract document strictly: every failure names the JSON path of the field.
 * Internal to libnpc_runtime. */
#ifndef NPC_CHECK_H
#define NPC_CHECK_H

#include <stddef.h>

#include "json.h"

typedef struct {
    char *error;
    size_t error_size;
} checker;

#define CHECK_PATH 160 /* room for one JSON path */

/* Writes "PATH: REASON (expected EXPECTED)" into the checker's buffer; returns -1. */
int check_fail(checker *c, const char *path, const char *reason, const char *expected);
/* `v` must be an object whose keys are all among `allowed` (NULL-terminated) and that holds every
 * key of `required` (NULL-terminated). */
int check_object(checker *c, const json_value *v, const char *path, const char *const *required,
                 const char *const *allowed);
int check_number(checker *c, const json_value *v, const char *path, double lo, double hi, int lo_open,
                 double *out);
int check_bool(checker *c, const json_value *v, const char *path, int *out);
int check_string(checker *c, const json_value *v, const char *path, const char **out);
int check_array(checker *c, const json_value *v, const char *path, int non_empty);
/* path + "." + key, or path + "[" + index + "]", into `out` (CHECK_PATH bytes). */
void path_key(char *out, const char *path, const char *key);
void path_index(char *out, const char *path, size_t index);

#endif
