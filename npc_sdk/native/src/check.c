#include "check.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

int check_fail(checker *c, const char *path, const char *reason, const char *expected) {
    if (c->error && c->error_size) {
        if (expected)
            snprintf(c->error, c->error_size, "%s: %s (expected %s)", path, reason, expected);
        else
            snprintf(c->error, c->error_size, "%s: %s", path, reason);
    }
    return -1;
}

static int listed(const char *const *list, const char *key) {
    for (; list && *list; list++)
        if (strcmp(*list, key) == 0) return 1;
    return 0;
}

int check_object(checker *c, const json_value *v, const char *path, const char *const *required,
                 const char *const *allowed) {
    char at[CHECK_PATH], why[96];
    size_t k;
    if (!v || v->type != JSON_OBJECT) {
        snprintf(why, sizeof why, "is %s", v ? json_type_name(v->type) : "missing");
        return check_fail(c, path, why, "an object");
    }
    for (k = 0; k < v->count; k++) {
        if (!listed(required, v->keys[k]) && !listed(allowed, v->keys[k])) {
            path_key(at, path, v->keys[k]);
            return check_fail(c, at, "unknown key", NULL);
        }
    }
    for (; required && *required; required++) {
        if (!json_get(v, *required)) {
            path_key(at, path, *required);
            return check_fail(c, at, "missing", NULL);
        }
    }
    return 0;
}

int check_number(checker *c, const json_value *v, const char *path, double lo, double hi, int lo_open,
                 double *out) {
    char why[96], expected[96];
    if (!v || v->type != JSON_NUMBER) {
        snprintf(why, sizeof why, "is %s", v ? json_type_name(v->type) : "missing");
        return check_fail(c, path, why, "a number");
    }
    if (v->number < lo || (lo_open && v->number <= lo) || v->number > hi) {
        snprintf(why, sizeof why, "is %.17g", v->number);
        if (isinf(hi))
            snprintf(expected, sizeof expected, "a number %s %g", lo_open ? ">" : ">=", lo);
        else
            snprintf(expected, sizeof expected, "a number in %s%g, %g]", lo_open ? "(" : "[", lo, hi);
        return check_fail(c, path, why, expected);
    }
    *out = v->number;
    return 0;
}

int check_bool(checker *c, const json_value *v, const char *path, int *out) {
    char why[96];
    if (!v || (v->type != JSON_TRUE && v->type != JSON_FALSE)) {
        snprintf(why, sizeof why, "is %s", v ? json_type_name(v->type) : "missing");
        return check_fail(c, path, why, "true or false");
    }
    *out = v->type == JSON_TRUE;
    return 0;
}

int check_string(checker *c, const json_value *v, const char *path, const char **out) {
    char why[96];
    if (!v || v->type != JSON_STRING) {
        snprintf(why, sizeof why, "is %s", v ? json_type_name(v->type) : "missing");
        return check_fail(c, path, why, "a string");
    }
    *out = v->string;
    return 0;
}

int check_array(checker *c, const json_value *v, const char *path, int non_empty) {
    char why[96];
    if (!v || v->type != JSON_ARRAY) {
        snprintf(why, sizeof why, "is %s", v ? json_type_name(v->type) : "missing");
        return check_fail(c, path, why, "an array");
    }
    if (non_empty && v->count == 0) return check_fail(c, path, "is empty", "at least one item");
    return 0;
}

void path_key(char *out, const char *path, const char *key) { snprintf(out, CHECK_PATH, "%s.%s", path, key); }

void path_index(char *out, const char *path, size_t index) {
    snprintf(out, CHECK_PATH, "%s[%lu]", path, (unsigned long)index);
}
