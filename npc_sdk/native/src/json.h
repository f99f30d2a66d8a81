/* A small strict JSON reader (RFC 8259) for the contract document: parse once, read, free.
 * Internal to libnpc_runtime. */
#ifndef NPC_JSON_H
#define NPC_JSON_H

#include <stddef.h>

typedef enum { JSON_NULL, JSON_FALSE, JSON_TRUE, JSON_NUMBER, JSON_STRING, JSON_ARRAY, JSON_OBJECT } json_type;

typedef struct json_value {
    json_type type;
    double number;             /* JSON_NUMBER */
    char *string;              /* JSON_STRING: UTF-8, NUL-terminated (no NUL inside: refused) */
    size_t count;              /* JSON_ARRAY, JSON_OBJECT: how many items */
    struct json_value *items;  /* JSON_ARRAY, JSON_OBJECT: the values */
    char **keys;               /* JSON_OBJECT: the keys, one per item */
} json_value;

#define JSON_MAX_DEPTH 64
#define JSON_MAX_STRING (1024 * 1024) /* bytes of one string: a contract holds names, not data */

/* Parse `length` bytes of `text` into `*out` (free it with json_free). Returns 0, or -1 with a
 * message naming the line and column in `error` (of `error_size` bytes). */
int json_parse(const char *text, size_t length, json_value *out, char *error, size_t error_size);
void json_free(json_value *value);
/* The whole file at `path` in a new NUL-terminated buffer (free it), its size in *length when not
 * NULL; NULL when it cannot be read. */
char *json_read_file(const char *path, size_t *length);

/* The member `key` of an object, or NULL (also when `object` is not an object). */
const json_value *json_get(const json_value *object, const char *key);
const char *json_type_name(json_type type);

#endif
