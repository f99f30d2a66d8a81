/* The calling thread's last error message (error.h). */
#include <stdarg.h>
#include <stdio.h>

#include "error.h"
#include "npc_sdk.h"

#define ERROR_SIZE 512

#if defined(__GNUC__) || defined(__clang__)
#define THREAD_LOCAL __thread
#else
#define THREAD_LOCAL /* one message for all threads */
#endif

static THREAD_LOCAL char last_error[ERROR_SIZE];

int npc_fail(int code, const char *fmt, ...) {
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_error, sizeof last_error, fmt, ap);
    va_end(ap);
    return code;
}

int npc_ok(void) {
    last_error[0] = '\0';
    return NPC_OK;
}

const char *npc_last_error(void) { return last_error; }
