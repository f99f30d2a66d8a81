/* Command selection: npc_sdk/runtime/sampling.py, word for word. */
#include <math.h>

#include "error.h"
#include "sampling.h"

uint64_t sampler_next(npc_sampler *s) {
    uint64_t z = (s->state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

int sample_command(npc_sampler *s, const float *probs, int count) {
    double total = 0.0, acc = 0.0, u;
    int k, last = 0;
    for (k = 0; k < count; k++) total += (double)probs[k];
    u = (double)(sampler_next(s) >> 11) * (1.0 / 9007199254740992.0) * total;
    for (k = 0; k < count; k++) {
        if ((double)probs[k] > 0.0) last = k;
        acc += (double)probs[k];
        if (u < acc) return k;
    }
    return last;
}

int greedy_command(const float *probs, int count) {
    int k, best = 0;
    for (k = 1; k < count; k++)
        if (probs[k] > probs[best]) best = k;
    return best;
}

int npc_sampler_seed(npc_sampler *s, uint64_t seed) {
    if (!s) return npc_fail(NPC_ERR_ARGUMENT, "npc_sampler_seed: sampler is NULL");
    s->state = seed;
    return npc_ok();
}

int npc_sampler_next(npc_sampler *s, uint64_t *word_out) {
    if (!s || !word_out) return npc_fail(NPC_ERR_ARGUMENT, "npc_sampler_next: a NULL argument");
    *word_out = sampler_next(s);
    return npc_ok();
}

static int check_probs(const char *call, const float *probs, int32_t count, const int32_t *out) {
    int32_t k;
    if (!probs || !out) return npc_fail(NPC_ERR_ARGUMENT, "%s: a NULL argument", call);
    if (count < 1 || count > 64) return npc_fail(NPC_ERR_RANGE, "%s: count is %d, expected 1..64", call, (int)count);
    for (k = 0; k < count; k++)
        if (!(probs[k] >= 0.0f) || !isfinite(probs[k]))
            return npc_fail(NPC_ERR_RANGE, "%s: probability %d is %g, expected a finite number >= 0", call, (int)k,
                            (double)probs[k]);
    return 0;
}

int npc_sample_command(npc_sampler *s, const float *probs, int32_t count, int32_t *command_out) {
    int rc;
    if (!s) return npc_fail(NPC_ERR_ARGUMENT, "npc_sample_command: sampler is NULL");
    if ((rc = check_probs("npc_sample_command", probs, count, command_out)) != 0) return rc;
    *command_out = sample_command(s, probs, count);
    return npc_ok();
}

int npc_greedy_command(const float *probs, int32_t count, int32_t *command_out) {
    int rc;
    if ((rc = check_probs("npc_greedy_command", probs, count, command_out)) != 0) return rc;
    *command_out = greedy_command(probs, count);
    return npc_ok();
}
