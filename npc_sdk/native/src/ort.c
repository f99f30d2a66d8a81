/* The onnxruntime backend: libonnxruntime loaded at run time through its C API (OrtGetApiBase),
 * so the core links nothing but libc and libm and a game without onnxruntime never loads it.
 * Only the calls below are used; their places in the OrtApi table are those of onnxruntime's
 * published header (append-only since API 1), and the table is requested at NPC_ORT_API_VERSION:
 * an older library is refused by name. npc_group_create is npc_sdk.h's entry point on this backend.
 * On Windows the library is onnxruntime.dll (LoadLibrary), and a model path goes to onnxruntime as
 * UTF-16 (its ORTCHAR_T there is wchar_t). */
#ifdef _WIN32
#define WIN32_LEAN_AND_MEAN
#include <windows.h>
#else
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#endif
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "group.h"
#include "npc_runtime.h"

#define NPC_ORT_API_VERSION 13 /* onnxruntime 1.13 (2022) or newer */

typedef struct OrtStatus OrtStatus;
typedef void (*ort_fn)(void);
typedef struct {
    const void *(*GetApi)(uint32_t version);
    const char *(*GetVersionString)(void);
} ort_api_base;

/* indices into the OrtApi table */
enum {
    GET_ERROR_MESSAGE = 2,
    CREATE_ENV = 3,
    CREATE_SESSION = 7,
    RUN = 9,
    CREATE_SESSION_OPTIONS = 10,
    SET_INTRA_OP_THREADS = 24,
    SET_INTER_OP_THREADS = 25,
    SESSION_GET_INPUT_COUNT = 30,
    SESSION_GET_OUTPUT_COUNT = 31,
    SESSION_GET_INPUT_TYPE_INFO = 33,
    SESSION_GET_OUTPUT_TYPE_INFO = 34,
    SESSION_GET_INPUT_NAME = 36,
    SESSION_GET_OUTPUT_NAME = 37,
    CREATE_TENSOR_WITH_DATA = 49,
    GET_TENSOR_MUTABLE_DATA = 51,
    CAST_TYPE_INFO_TO_TENSOR_INFO = 55,
    GET_TENSOR_ELEMENT_TYPE = 60,
    GET_DIMENSIONS_COUNT = 61,
    GET_DIMENSIONS = 62,
    CREATE_CPU_MEMORY_INFO = 69,
    ALLOCATOR_FREE = 76,
    GET_DEFAULT_ALLOCATOR = 78,
    RELEASE_ENV = 92,
    RELEASE_STATUS = 93,
    RELEASE_MEMORY_INFO = 94,
    RELEASE_SESSION = 95,
    RELEASE_VALUE = 96,
    RELEASE_TYPE_INFO = 98,
    RELEASE_SESSION_OPTIONS = 100
};

typedef const char *(*get_error_message_fn)(const OrtStatus *);
typedef OrtStatus *(*create_env_fn)(int level, const char *logid, void **out);
typedef OrtStatus *(*create_session_fn)(const void *env, const char *path, const void *options, void **out);
typedef OrtStatus *(*run_fn)(void *session, const void *run_options, const char *const *input_names,
                             const void *const *inputs, size_t input_len, const char *const *output_names,
                             size_t output_len, void **outputs);
typedef OrtStatus *(*create_options_fn)(void **out);
typedef OrtStatus *(*set_threads_fn)(void *options, int threads);
typedef OrtStatus *(*count_fn)(const void *session, size_t *out);
typedef OrtStatus *(*name_fn)(const void *session, size_t index, void *allocator, char **out);
typedef OrtStatus *(*create_tensor_fn)(const void *info, void *data, size_t bytes, const int64_t *shape,
                                       size_t shape_len, int type, void **out);
typedef OrtStatus *(*mutable_data_fn)(void *value, void **out);
typedef OrtStatus *(*cpu_memory_info_fn)(int allocator_type, int mem_type, void **out);
typedef OrtStatus *(*allocator_free_fn)(void *allocator, void *p);
typedef OrtStatus *(*default_allocator_fn)(void **out);
typedef void (*release_fn)(void *);
typedef OrtStatus *(*type_info_fn)(const void *session, size_t index, void **out);
typedef OrtStatus *(*cast_tensor_info_fn)(const void *type_info, const void **out);
typedef OrtStatus *(*element_type_fn)(const void *info, int *out);
typedef OrtStatus *(*dims_count_fn)(const void *info, size_t *out);
typedef OrtStatus *(*dims_fn)(const void *info, int64_t *values, size_t count);

typedef struct {
    void *library;
    const ort_fn *api;
    void *env, *options, *session, *memory;
    int frames, linear_size;
    size_t probs_index; /* where "probs" is among the model's outputs */
    char error[256];
} ort_backend;

#define CALL(b, index, type) ((type)(b)->api[index])

static int status_error(ort_backend *b, OrtStatus *status, const char *what) {
    if (!status) return 0;
    snprintf(b->error, sizeof b->error, "%s: %s", what, CALL(b, GET_ERROR_MESSAGE, get_error_message_fn)(status));
    CALL(b, RELEASE_STATUS, release_fn)(status);
    return -1;
}

static void backend_free(ort_backend *b) {
    if (!b) return;
    if (b->api) {
        if (b->memory) CALL(b, RELEASE_MEMORY_INFO, release_fn)(b->memory);
        if (b->session) CALL(b, RELEASE_SESSION, release_fn)(b->session);
        if (b->options) CALL(b, RELEASE_SESSION_OPTIONS, release_fn)(b->options);
        if (b->env) CALL(b, RELEASE_ENV, release_fn)(b->env);
    }
    /* the library stays loaded: onnxruntime keeps process-wide state that dlclose would tear down */
    free(b);
}

#ifdef _WIN32
#define DEFAULT_LIBRARY "onnxruntime.dll"
static void *open_library(const char *path) { return (void *)LoadLibraryA(path); }
static void *library_symbol(void *library, const char *name) {
    FARPROC f = GetProcAddress((HMODULE)library, name);
    void *p;
    memcpy(&p, &f, sizeof p);
    return p;
}
#else
#define DEFAULT_LIBRARY "libonnxruntime.so"
static void *open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void *library_symbol(void *library, const char *name) { return dlsym(library, name); }
#endif

/* onnxruntime's CreateSession takes an ORTCHAR_T path: char (UTF-8) on POSIX, wchar_t on Windows. */
static OrtStatus *create_session(ort_backend *b, const char *path) {
#ifdef _WIN32
    typedef OrtStatus *(*create_session_w_fn)(const void *env, const wchar_t *path, const void *options, void **out);
    wchar_t wide[1024];
    if (!MultiByteToWideChar(CP_UTF8, 0, path, -1, wide, (int)(sizeof wide / sizeof wide[0]))) wide[0] = 0;
    return CALL(b, CREATE_SESSION, create_session_w_fn)(b->env, wide, b->options, &b->session);
#else
    return CALL(b, CREATE_SESSION, create_session_fn)(b->env, path, b->options, &b->session);
#endif
}

/* The library: NPC_ONNXRUNTIME names it, else the loader's search path. */
static int load_library(ort_backend *b) {
    const char *named = getenv("NPC_ONNXRUNTIME");
    const char *tries[3];
    int i, n = 0;
    ort_api_base *(*get_base)(void);
    void *sym;
    const ort_api_base *base;
    const void *api;
    if (named && *named) tries[n++] = named;
    else {
        tries[n++] = DEFAULT_LIBRARY;
        tries[n++] = "libonnxruntime.so.1";
    }
    for (i = 0; i < n && !b->library; i++) b->library = open_library(tries[i]);
    if (!b->library) {
        snprintf(b->error, sizeof b->error, "onnxruntime's C library not found (%s); set NPC_ONNXRUNTIME to its path",
                 named && *named ? named : DEFAULT_LIBRARY);
        return -1;
    }
    sym = library_symbol(b->library, "OrtGetApiBase");
    if (!sym) {
        snprintf(b->error, sizeof b->error, "%s has no OrtGetApiBase: not onnxruntime's C library", tries[i - 1]);
        return -1;
    }
    memcpy(&get_base, &sym, sizeof get_base); /* POSIX: a data pointer from dlsym is a function */
    base = get_base();
    api = base ? base->GetApi(NPC_ORT_API_VERSION) : NULL;
    if (!api) {
        snprintf(b->error, sizeof b->error, "onnxruntime %s is older than this runtime needs (C API %d, 1.13)",
                 base ? base->GetVersionString() : "?", NPC_ORT_API_VERSION);
        return -1;
    }
    b->api = (const ort_fn *)api;
    return 0;
}

static int check_names(ort_backend *b, int inputs) {
    static const char *const want_in[] = {"visual", "linear"};
    void *allocator = NULL;
    size_t count = 0, k;
    int found = 0, failed = 0;
    if (status_error(b, CALL(b, GET_DEFAULT_ALLOCATOR, default_allocator_fn)(&allocator), "onnxruntime") ||
        status_error(b, CALL(b, inputs ? SESSION_GET_INPUT_COUNT : SESSION_GET_OUTPUT_COUNT, count_fn)(b->session, &count),
                     "onnxruntime"))
        return -1;
    for (k = 0; k < count; k++) {
        char *name = NULL;
        if (status_error(b, CALL(b, inputs ? SESSION_GET_INPUT_NAME : SESSION_GET_OUTPUT_NAME, name_fn)(b->session, k,
                                                                                                     allocator, &name),
                         "onnxruntime"))
            return -1;
        if (inputs) {
            if (k < 2 && strcmp(name, want_in[k]) == 0) found++;
            else failed = 1;
        } else if (strcmp(name, "probs") == 0) {
            found = 1;
            b->probs_index = k;
        }
        CALL(b, ALLOCATOR_FREE, allocator_free_fn)(allocator, name);
    }
    if (inputs && (failed || found != 2 || count != 2)) {
        snprintf(b->error, sizeof b->error, "the model's inputs are not (visual, linear): not a feed-forward npc-sdk policy");
        return 1;
    }
    if (!inputs && !found) {
        snprintf(b->error, sizeof b->error, "the model has no output \"probs\"");
        return 1;
    }
    return 0;
}

/* The shape of input (or output) ``index`` as the model declares it: a float tensor of ``want_n``
 * dimensions whose fixed sizes are ``want`` (a size of -1 in either is free: the batch). 0 when it
 * matches, 1 (b->error says why) when not, -1 when onnxruntime fails. */
static int check_shape(ort_backend *b, int input, size_t index, const char *name, const int64_t *want, size_t want_n) {
    void *info = NULL;
    const void *tensor = NULL;
    int64_t dims[8];
    size_t n = 0, k;
    int type = 0, rc = -1;
    char got[64] = "", need[64] = ""; /* with the name capped, the message fits b->error */
    if (status_error(b, CALL(b, input ? SESSION_GET_INPUT_TYPE_INFO : SESSION_GET_OUTPUT_TYPE_INFO, type_info_fn)(
                            b->session, index, &info), "onnxruntime"))
        return -1;
    if (status_error(b, CALL(b, CAST_TYPE_INFO_TO_TENSOR_INFO, cast_tensor_info_fn)(info, &tensor), "onnxruntime"))
        goto done;
    if (!tensor) { /* a sequence or a map, not a tensor */
        snprintf(b->error, sizeof b->error, "the model's %s \"%.16s\" is not a tensor", input ? "input" : "output", name);
        rc = 1;
        goto done;
    }
    if (status_error(b, CALL(b, GET_TENSOR_ELEMENT_TYPE, element_type_fn)(tensor, &type), "onnxruntime") ||
        status_error(b, CALL(b, GET_DIMENSIONS_COUNT, dims_count_fn)(tensor, &n), "onnxruntime"))
        goto done;
    if (n <= 8 && status_error(b, CALL(b, GET_DIMENSIONS, dims_fn)(tensor, dims, n), "onnxruntime")) goto done;
    rc = 0;
    if (type != 1 || n != want_n) rc = 1; /* ONNX_TENSOR_ELEMENT_DATA_TYPE_FLOAT */
    for (k = 0; !rc && k < n; k++)
        if (dims[k] >= 0 && want[k] >= 0 && dims[k] != want[k]) rc = 1;
    if (rc) {
        if (n > 8) /* dims was not read: say how many there are */
            snprintf(got, sizeof got, "%lld dimensions", (long long)n);
        for (k = 0; n <= 8 && k < n; k++)
            snprintf(got + strlen(got), sizeof got - strlen(got), "%s%lld", k ? ", " : "", (long long)dims[k]);
        for (k = 0; k < want_n; k++)
            snprintf(need + strlen(need), sizeof need - strlen(need), "%s%lld", k ? ", " : "", (long long)want[k]);
        snprintf(b->error, sizeof b->error, "the model's %s \"%.16s\" is %s[%s], the sidecar contract says float[%s] (-1: any)",
                 input ? "input" : "output", name, type == 1 ? "float" : "a non-float tensor ", got, need);
    }
done:
    CALL(b, RELEASE_TYPE_INFO, release_fn)(info); /* tensor belongs to info */
    return rc;
}

/* The model's inputs and output against the sidecar's frame_stack and linear_size: a sidecar beside
 * another model is refused here, not at the first decision. */
static int check_shapes(ort_backend *b) {
    const int64_t visual[4] = {-1, b->frames, NPC_IMAGE_SIZE, NPC_IMAGE_SIZE};
    const int64_t linear[2] = {-1, (int64_t)b->frames * b->linear_size}, probs[2] = {-1, NPC_NUM_COMMANDS};
    int rc;
    if ((rc = check_shape(b, 1, 0, "visual", visual, 4)) != 0) return rc;
    if ((rc = check_shape(b, 1, 1, "linear", linear, 2)) != 0) return rc;
    return check_shape(b, 0, b->probs_index, "probs", probs, 2);
}

static int ort_policy(void *user, int32_t n, const float *visual, const float *linear, float *probs) {
    ort_backend *b = user;
    const char *in_names[2] = {"visual", "linear"}, *out_names[1] = {"probs"};
    int64_t vshape[4], lshape[2];
    void *inputs[2] = {NULL, NULL}, *outputs[1] = {NULL}, *data = NULL;
    size_t nv = (size_t)n * (size_t)b->frames * NPC_IMAGE_SIZE * NPC_IMAGE_SIZE, nl = (size_t)n * (size_t)b->frames * (size_t)b->linear_size;
    int rc = -1;
    vshape[0] = n;
    vshape[1] = b->frames;
    vshape[2] = vshape[3] = 30;
    lshape[0] = n;
    lshape[1] = (int64_t)b->frames * b->linear_size;
    /* onnxruntime reads the inputs, it does not write them */
    if (status_error(b, CALL(b, CREATE_TENSOR_WITH_DATA, create_tensor_fn)(b->memory, (void *)visual, nv * 4,
                                                                          vshape, 4, 1, &inputs[0]), "onnxruntime") ||
        status_error(b, CALL(b, CREATE_TENSOR_WITH_DATA, create_tensor_fn)(b->memory, (void *)linear, nl * 4,
                                                                          lshape, 2, 1, &inputs[1]), "onnxruntime"))
        goto done;
    if (status_error(b, CALL(b, RUN, run_fn)(b->session, NULL, in_names, (const void *const *)inputs, 2, out_names, 1,
                                            outputs), "onnxruntime run"))
        goto done;
    if (status_error(b, CALL(b, GET_TENSOR_MUTABLE_DATA, mutable_data_fn)(outputs[0], &data), "onnxruntime"))
        goto done;
    memcpy(probs, data, (size_t)n * 6 * sizeof(float));
    rc = 0;
done:
    if (inputs[0]) CALL(b, RELEASE_VALUE, release_fn)(inputs[0]);
    if (inputs[1]) CALL(b, RELEASE_VALUE, release_fn)(inputs[1]);
    if (outputs[0]) CALL(b, RELEASE_VALUE, release_fn)(outputs[0]);
    return rc;
}

static void ort_release(void *user) { backend_free(user); }

int npc_group_create(const char *model_path, int32_t greedy, uint64_t seed, npc_group **out) {
    npc_group *group = NULL; /* *out is written only on success: a failed call changes nothing */
    ort_backend *b;
    char *contract;
    size_t len;
    FILE *f;
    int rc;
    const npc_observation_spec *spec;
    if (!out) return group_fail(NPC_ERR_ARGUMENT, "npc_group_create: out is NULL");
    if (!model_path) return group_fail(NPC_ERR_ARGUMENT, "npc_group_create: model_path is NULL");
    if (!(f = fopen(model_path, "rb"))) return group_fail(NPC_ERR_IO, "%s: cannot be read", model_path);
    fclose(f);
    len = strlen(model_path);
    if (!(contract = malloc(len + 16))) return group_fail(NPC_ERR_INTERNAL, "npc_group_create: out of memory");
    memcpy(contract, model_path, len + 1);
    if (len > 5 && strcmp(contract + len - 5, ".onnx") == 0) contract[len - 5] = '\0';
    strcat(contract, ".npc.json"); /* the contract export writes beside the model */
    if (!(b = calloc(1, sizeof *b))) {
        free(contract);
        return group_fail(NPC_ERR_INTERNAL, "npc_group_create: out of memory");
    }
    rc = group_create(contract, ort_policy, b, ort_release, greedy, seed, &group);
    free(contract);
    if (rc != NPC_OK) {
        backend_free(b);
        return rc;
    }
    spec = group_spec(group);
    b->frames = spec->frame_stack;
    b->linear_size = spec->linear_size;
    if (load_library(b)) goto internal;
    if (status_error(b, CALL(b, CREATE_ENV, create_env_fn)(3, "npc-sdk", &b->env), "onnxruntime") ||
        status_error(b, CALL(b, CREATE_SESSION_OPTIONS, create_options_fn)(&b->options), "onnxruntime") ||
        status_error(b, CALL(b, SET_INTRA_OP_THREADS, set_threads_fn)(b->options, 1), "onnxruntime") ||
        status_error(b, CALL(b, SET_INTER_OP_THREADS, set_threads_fn)(b->options, 1), "onnxruntime") ||
        status_error(b, CALL(b, CREATE_CPU_MEMORY_INFO, cpu_memory_info_fn)(0, 0, &b->memory), "onnxruntime"))
        goto internal;
    if (status_error(b, create_session(b, model_path), model_path)) {
        rc = group_fail(NPC_ERR_IO, "%s", b->error); /* not a model onnxruntime can load */
        goto fail;
    }
    if ((rc = check_names(b, 1)) != 0 || (rc = check_names(b, 0)) != 0 || (rc = check_shapes(b)) != 0) {
        rc = group_fail(rc < 0 ? NPC_ERR_INTERNAL : NPC_ERR_CONTRACT, "%s: %s", model_path, b->error);
        goto fail;
    }
    *out = group;
    return group_fail(NPC_OK, "");
internal:
    rc = group_fail(NPC_ERR_INTERNAL, "%s", b->error);
fail: {
    char keep[512];
    snprintf(keep, sizeof keep, "%s", npc_last_error());
    npc_group_destroy(group); /* frees the backend too */
    return group_fail(rc, "%s", keep);
}
}
