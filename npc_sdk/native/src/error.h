/* The one error channel of libnpc_runtime: every failing call sets the calling thread's message,
 * which npc_last_error() returns, and returns one of npc_sdk.h's NPC_* codes. Internal. */
#ifndef NPC_ERROR_H
#define NPC_ERROR_H

/* Sets the calling thread's npc_last_error() message (printf-style) and returns `code`. */
int npc_fail(int code, const char *fmt, ...);
/* Clears the message and returns NPC_OK: what a successful call ends with. */
int npc_ok(void);

#endif
