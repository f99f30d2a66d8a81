/* Command selection: npc_sdk/runtime/sampling.py, word for word. */
#include "npc_runtime.h"

void npc_sampler_seed(npc_sampler *s, uint64_t seed) {
    if (s) s->state = seed;
}

uint64_t npc_sampler_next(npc_sampler *s) {
    uint64_t z = (s->state += UINT64_C(0x9E3779B97F4A7C15));
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    return z ^ (z >> 31);
}

int npc_sample_command(npc_sampler *s, const float *probs, int count) {
    double total = 0.0, acc = 0.0, u;
    int k, last = 0;
    for (k = 0; k < count; k++) total += (double)probs[k];
    u = (double)(npc_sampler_next(s) >> 11) * (1.0 / 9007199254740992.0) * total;
    for (k = 0; k < count; k++) {
        if ((double)probs[k] > 0.0) last = k;
        acc += (double)probs[k];
        if (u < acc) return k;
    }
    return last;
}

int npc_greedy_command(const float *probs, int count) {
    int k, best = 0;
    for (k = 1; k < count; k++)
        if (probs[k] > probs[best]) best = k;
    return best;
}
