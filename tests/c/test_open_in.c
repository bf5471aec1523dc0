/* A heap-free target in miniature: the `--emit-c` export opened with refgov_open_in in a
 * static buffer and stepped, with no malloc anywhere in the program (tests/c/run.sh checks
 * valgrind's heap summary: 0 allocs). Exit 0 when everything holds; messages only on failure
 * (stderr is unbuffered, so printing them allocates nothing either). */
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "refgov.h"
#include "refgov_design.h"

#define POOL (4u << 20)

static unsigned char pool[POOL + 64];

static int fail(const char *what, refgov_status s) {
    fputs("test_open_in: ", stderr);
    fputs(what, stderr);
    fputs(": ", stderr);
    fputs(refgov_status_str(s), stderr);
    fputc('\n', stderr);
    return 1;
}

int main(void) {
    void *mem = (void *)(((uintptr_t)pool + 63u) & ~(uintptr_t)63u);
    refgov_governor *g = NULL;
    refgov_decision d;
    double x[REFGOV_DESIGN_N];
    refgov_status s;
    int k, i;
    if ((s = refgov_check_abi(REFGOV_ABI_VERSION)) != REFGOV_OK) {
        return fail("abi", s);
    }
    s = refgov_open_in(mem, POOL, refgov_design_bundle, refgov_design_bundle_len, &g);
    if (s != REFGOV_OK) {
        return fail("open_in", s);
    }
    if (strcmp(refgov_design_id(g), REFGOV_DESIGN_ID) != 0 ||
        refgov_state_len(g) != REFGOV_DESIGN_N) {
        return fail("design id / state length", REFGOV_OK);
    }
    for (k = 0; k < 2000; k++) {
        for (i = 0; i < REFGOV_DESIGN_N; i++) {
            x[i] = 1e-4 * (double)((k * 7 + i * 3) % 11 - 5) / (double)(1 + i);
        }
        s = refgov_step(g, x, REFGOV_DESIGN_N, (k / 500) % 2 ? 1e-4 : 0.0, &d);
        if (s != REFGOV_OK || d.r != d.r || d.alpha != d.alpha) {
            return fail("step", s);
        }
    }
    if ((s = refgov_reset(g, 0.0)) != REFGOV_OK) {
        return fail("reset", s);
    }
    /* Released by releasing the memory: nothing to do for a static pool. */
    return 0;
}
