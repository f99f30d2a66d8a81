/* A small strict JSON reader: see json.h. Numbers are checked against the JSON grammar and then
 * converted by strtod in the C locale's sense (the host's locale decimal point is honoured). */
#include "json.h"

#include <locale.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    const char *s;
    size_t n, i;
    char *error;
    size_t error_size;
    int depth;
} parser;

static int fail(parser *p, const char *what) {
    size_t line = 1, col = 1, k;
    for (k = 0; k < p->i && k < p->n; k++) {
        if (p->s[k] == '\n') {
            line++;
            col = 1;
        } else {
            col++;
        }
    }
    if (p->error && p->error_size)
        snprintf(p->error, p->error_size, "JSON line %lu column %lu: %s", (unsigned long)line,
                 (unsigned long)col, what);
    return -1;
}

static void skip_space(parser *p) {
    while (p->i < p->n) {
        char c = p->s[p->i];
        if (c != ' ' && c != '\t' && c != '\n' && c != '\r') break;
        p->i++;
    }
}

static int parse_value(parser *p, json_value *v);

static int literal(parser *p, const char *word, json_type type, json_value *v) {
    size_t len = strlen(word);
    if (p->n - p->i < len || memcmp(p->s + p->i, word, len) != 0) return fail(p, "unexpected character");
    p->i += len;
    v->type = type;
    return 0;
}

static int hex4(parser *p, unsigned *out) {
    unsigned x = 0;
    int k;
    if (p->n - p->i < 4) return fail(p, "truncated \\u escape");
    for (k = 0; k < 4; k++) {
        char c = p->s[p->i + k];
        x <<= 4;
        if (c >= '0' && c <= '9') x |= (unsigned)(c - '0');
        else if (c >= 'a' && c <= 'f') x |= (unsigned)(c - 'a' + 10);
        else if (c >= 'A' && c <= 'F') x |= (unsigned)(c - 'A' + 10);
        else return fail(p, "bad \\u escape");
    }
    p->i += 4;
    *out = x;
    return 0;
}

static size_t put_utf8(char *o, unsigned cp) {
    if (cp < 0x80) {
        o[0] = (char)cp;
        return 1;
    }
    if (cp < 0x800) {
        o[0] = (char)(0xC0 | (cp >> 6));
        o[1] = (char)(0x80 | (cp & 0x3F));
        return 2;
    }
    if (cp < 0x10000) {
        o[0] = (char)(0xE0 | (cp >> 12));
        o[1] = (char)(0x80 | ((cp >> 6) & 0x3F));
        o[2] = (char)(0x80 | (cp & 0x3F));
        return 3;
    }
    o[0] = (char)(0xF0 | (cp >> 18));
    o[1] = (char)(0x80 | ((cp >> 12) & 0x3F));
    o[2] = (char)(0x80 | ((cp >> 6) & 0x3F));
    o[3] = (char)(0x80 | (cp & 0x3F));
    return 4;
}

/* At the opening quote: the string's UTF-8 bytes in a new buffer. An escape never makes the text
 * longer than its source, so the source length bounds the buffer. */
static int parse_string(parser *p, char **out) {
    size_t start = ++p->i, end = start, len = 0;
    char *buf;
    while (end < p->n && p->s[end] != '"') {
        if (p->s[end] == '\\') end++;
        end++;
    }
    if (end >= p->n) return fail(p, "unterminated string");
    if (end - start > JSON_MAX_STRING) return fail(p, "a string longer than 1 MiB");
    buf = malloc(end - start + 1);
    if (!buf) return fail(p, "out of memory");
    while (p->i < end) {
        unsigned char c = (unsigned char)p->s[p->i];
        if (c < 0x20) {
            free(buf);
            return fail(p, "control character in a string");
        }
        if (c != '\\') {
            buf[len++] = (char)c;
            p->i++;
            continue;
        }
        p->i++;
        c = (unsigned char)p->s[p->i++];
        switch (c) {
        case '"': buf[len++] = '"'; break;
        case '\\': buf[len++] = '\\'; break;
        case '/': buf[len++] = '/'; break;
        case 'b': buf[len++] = '\b'; break;
        case 'f': buf[len++] = '\f'; break;
        case 'n': buf[len++] = '\n'; break;
        case 'r': buf[len++] = '\r'; break;
        case 't': buf[len++] = '\t'; break;
        case 'u': {
            unsigned cp, lo;
            if (hex4(p, &cp)) {
                free(buf);
                return -1;
            }
            if (cp >= 0xD800 && cp < 0xDC00) {
                if (p->n - p->i < 6 || p->s[p->i] != '\\' || p->s[p->i + 1] != 'u') {
                    free(buf);
                    return fail(p, "lone surrogate in a \\u escape");
                }
                p->i += 2;
                if (hex4(p, &lo) || lo < 0xDC00 || lo > 0xDFFF) {
                    free(buf);
                    return fail(p, "bad surrogate pair in a \\u escape");
                }
                cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
            } else if (cp >= 0xDC00 && cp < 0xE000) {
                free(buf);
                return fail(p, "lone surrogate in a \\u escape");
            }
            if (cp == 0) {
                free(buf);
                return fail(p, "NUL character in a string");
            }
            len += put_utf8(buf + len, cp);
            break;
        }
        default:
            free(buf);
            return fail(p, "bad escape in a string");
        }
    }
    p->i = end + 1;
    buf[len] = '\0';
    *out = buf;
    return 0;
}

static int parse_number(parser *p, json_value *v) {
    size_t start = p->i, len;
    char tmp[64], point = localeconv()->decimal_point[0];
    char *endp;
    if (p->i < p->n && p->s[p->i] == '-') p->i++;
    if (p->i < p->n && p->s[p->i] == '0') {
        p->i++;
    } else if (p->i < p->n && p->s[p->i] >= '1' && p->s[p->i] <= '9') {
        while (p->i < p->n && p->s[p->i] >= '0' && p->s[p->i] <= '9') p->i++;
    } else {
        return fail(p, "bad number");
    }
    if (p->i < p->n && p->s[p->i] == '.') {
        p->i++;
        if (!(p->i < p->n && p->s[p->i] >= '0' && p->s[p->i] <= '9')) return fail(p, "bad number");
        while (p->i < p->n && p->s[p->i] >= '0' && p->s[p->i] <= '9') p->i++;
    }
    if (p->i < p->n && (p->s[p->i] == 'e' || p->s[p->i] == 'E')) {
        p->i++;
        if (p->i < p->n && (p->s[p->i] == '+' || p->s[p->i] == '-')) p->i++;
        if (!(p->i < p->n && p->s[p->i] >= '0' && p->s[p->i] <= '9')) return fail(p, "bad number");
        while (p->i < p->n && p->s[p->i] >= '0' && p->s[p->i] <= '9') p->i++;
    }
    len = p->i - start;
    if (len >= sizeof tmp) return fail(p, "number longer than 63 characters");
    memcpy(tmp, p->s + start, len);
    tmp[len] = '\0';
    if (point != '.') {
        char *dot = strchr(tmp, '.');
        if (dot) *dot = point;
    }
    v->type = JSON_NUMBER;
    v->number = strtod(tmp, &endp);
    if (*endp != '\0') return fail(p, "bad number");
    if (!isfinite(v->number)) return fail(p, "number out of the range of a double");
    return 0;
}

static int grow(parser *p, json_value *v, size_t *cap, int object) {
    size_t c = *cap ? *cap * 2 : 8;
    json_value *items;
    if (v->count < *cap) return 0;
    items = realloc(v->items, c * sizeof *items);
    if (!items) return fail(p, "out of memory");
    v->items = items;
    if (object) {
        char **keys = realloc(v->keys, c * sizeof *keys);
        if (!keys) return fail(p, "out of memory");
        v->keys = keys;
    }
    *cap = c;
    return 0;
}

static int parse_container(parser *p, json_value *v, int object) {
    size_t cap = 0;
    char close = object ? '}' : ']';
    v->type = object ? JSON_OBJECT : JSON_ARRAY;
    if (++p->depth > JSON_MAX_DEPTH) return fail(p, "nested deeper than 64 levels");
    p->i++;
    skip_space(p);
    if (p->i < p->n && p->s[p->i] == close) {
        p->i++;
        p->depth--;
        return 0;
    }
    for (;;) {
        char *key = NULL;
        skip_space(p);
        if (object) {
            size_t k;
            if (p->i >= p->n || p->s[p->i] != '"') return fail(p, "expected a key string");
            if (parse_string(p, &key)) return -1;
            for (k = 0; k < v->count; k++) {
                if (strcmp(v->keys[k], key) == 0) {
                    free(key);
                    return fail(p, "duplicate key in an object");
                }
            }
            skip_space(p);
            if (p->i >= p->n || p->s[p->i] != ':') {
                free(key);
                return fail(p, "expected ':'");
            }
            p->i++;
        }
        if (grow(p, v, &cap, object)) {
            free(key);
            return -1;
        }
        memset(&v->items[v->count], 0, sizeof v->items[0]);
        if (object) v->keys[v->count] = key;
        v->count++; /* counted before parsing, so json_free frees a half-parsed item */
        if (parse_value(p, &v->items[v->count - 1])) return -1;
        skip_space(p);
        if (p->i < p->n && p->s[p->i] == ',') {
            p->i++;
            continue;
        }
        if (p->i < p->n && p->s[p->i] == close) {
            p->i++;
            p->depth--;
            return 0;
        }
        return fail(p, object ? "expected ',' or '}'" : "expected ',' or ']'");
    }
}

static int parse_value(parser *p, json_value *v) {
    skip_space(p);
    if (p->i >= p->n) return fail(p, "unexpected end of the document");
    switch (p->s[p->i]) {
    case '{': return parse_container(p, v, 1);
    case '[': return parse_container(p, v, 0);
    case '"':
        v->type = JSON_STRING;
        return parse_string(p, &v->string);
    case 't': return literal(p, "true", JSON_TRUE, v);
    case 'f': return literal(p, "false", JSON_FALSE, v);
    case 'n': return literal(p, "null", JSON_NULL, v);
    default: return parse_number(p, v);
    }
}

int json_parse(const char *text, size_t length, json_value *out, char *error, size_t error_size) {
    parser p;
    memset(out, 0, sizeof *out);
    if (!text) {
        if (error && error_size) snprintf(error, error_size, "no JSON text");
        return -1;
    }
    p.s = text;
    p.n = length;
    p.i = 0;
    p.error = error;
    p.error_size = error_size;
    p.depth = 0;
    if (p.n >= 3 && memcmp(p.s, "\xEF\xBB\xBF", 3) == 0) p.i = 3; /* a UTF-8 byte-order mark */
    if (parse_value(&p, out)) {
        json_free(out);
        return -1;
    }
    skip_space(&p);
    if (p.i != p.n) {
        fail(&p, "text after the document");
        json_free(out);
        return -1;
    }
    return 0;
}

void json_free(json_value *v) {
    size_t k;
    if (!v) return;
    if (v->type == JSON_STRING) free(v->string);
    if (v->type == JSON_ARRAY || v->type == JSON_OBJECT) {
        for (k = 0; k < v->count; k++) {
            json_free(&v->items[k]);
            if (v->keys) free(v->keys[k]);
        }
        free(v->items);
        free(v->keys);
    }
    memset(v, 0, sizeof *v);
}

const json_value *json_get(const json_value *o, const char *key) {
    size_t k;
    if (!o || o->type != JSON_OBJECT) return NULL;
    for (k = 0; k < o->count; k++)
        if (strcmp(o->keys[k], key) == 0) return &o->items[k];
    return NULL;
}

const char *json_type_name(json_type t) {
    switch (t) {
    case JSON_NULL: return "null";
    case JSON_FALSE:
    case JSON_TRUE: return "a boolean";
    case JSON_NUMBER: return "a number";
    case JSON_STRING: return "a string";
    case JSON_ARRAY: return "an array";
    case JSON_OBJECT: return "an object";
    }
    return "?";
}

char *json_read_file(const char *path, size_t *length) {
    FILE *f = fopen(path, "rb");
    char *buf = NULL;
    long n;
    if (!f) return NULL;
    if (fseek(f, 0, SEEK_END) == 0 && (n = ftell(f)) >= 0 && fseek(f, 0, SEEK_SET) == 0 &&
        (buf = malloc((size_t)n + 1)) != NULL) {
        if (fread(buf, 1, (size_t)n, f) != (size_t)n) {
            free(buf);
            buf = NULL;
        } else {
            buf[n] = '\0';
            if (length) *length = (size_t)n;
        }
    }
    fclose(f);
    return buf;
}
