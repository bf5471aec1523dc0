/* C test of the refgov C ABI (crates/refgov-capi), linked against librefgov_capi.a.
 *
 * test_capi SCALAR.bundle SCALAR.golden COMMAND.bundle COMMAND.golden BADDIR
 *           [F32.bundle F32.golden]  (an f32 scalar design: replayed with refgov_step_f32)
 *
 * - opens the bundles written by `refgov design` (both governors) with refgov_open and with
 *   refgov_open_in, and from the `--emit-c` export compiled into this program;
 * - replays the golden vectors written by `refgov design --golden` and requires every
 *   decision to equal the Python designer's bit for bit (r, alpha, r_opt as IEEE bits,
 *   status, guarantee) and the step status to match (REFGOV_ERR_INVALID_INPUT exactly for
 *   the records whose decision status is invalid input);
 * - exercises every status code: NULL pointers, bad handle, wrong length, non-finite input,
 *   wrong precision, workspace too small / misaligned, ABI mismatch, a caught panic, and one
 *   broken bundle per bundle status (BADDIR/manifest.txt, written by the bad_bundles example).
 * Prints "N passed, N failed" and exits nonzero on any failure. Run under valgrind by
 * tests/c/run.sh. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "refgov.h"
#include "refgov_design.h"

static int passed = 0;
static int failed = 0;

#define CHECK(cond, ...)                                                      \
    do {                                                                      \
        if (cond) {                                                           \
            passed++;                                                         \
        } else {                                                              \
            failed++;                                                         \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);              \
            fprintf(stderr, __VA_ARGS__);                                     \
            fputc('\n', stderr);                                              \
        }                                                                     \
    } while (0)

typedef struct {
    uint8_t *data;
    size_t len;
} blob;

static blob read_file(const char *path) {
    blob b = {NULL, 0};
    FILE *f = fopen(path, "rb");
    long size;
    if (f == NULL) {
        fprintf(stderr, "cannot open %s\n", path);
        exit(2);
    }
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    b.len = (size_t)size;
    b.data = malloc(b.len > 0 ? b.len : 1);
    if (b.data == NULL || fread(b.data, 1, b.len, f) != b.len) {
        fprintf(stderr, "cannot read %s\n", path);
        exit(2);
    }
    fclose(f);
    return b;
}

static uint32_t u32_at(const uint8_t *p) {
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

static double f64_at(const uint8_t *p) {
    double v;
    memcpy(&v, p, sizeof v); /* little-endian host (x86_64, aarch64) */
    return v;
}

static int32_t i32_at(const uint8_t *p) {
    int32_t v;
    memcpy(&v, p, sizeof v);
    return v;
}

static int same_bits(double a, double b) { return memcmp(&a, &b, sizeof a) == 0; }

/* A caller-owned workspace, aligned to 64 bytes by hand (C99 has no aligned_alloc). */
typedef struct {
    unsigned char *raw;
    void *mem;
} workspace;

static workspace workspace_new(size_t len, size_t offset) {
    workspace w;
    uintptr_t p;
    w.raw = malloc(len + 128);
    if (w.raw == NULL) {
        exit(2);
    }
    p = ((uintptr_t)w.raw + 63u) & ~(uintptr_t)63u;
    w.mem = (void *)(p + offset);
    return w;
}

/* Replays a golden file on g; returns the number of records. */
static size_t replay(refgov_governor *g, const blob *golden, const char *what) {
    const uint8_t *h = golden->data;
    uint32_t n, count, k, i, mismatches = 0;
    size_t rec;
    char id[33];
    double x[64];
    CHECK(golden->len >= 40 && memcmp(h, "RGOVGOLD", 8) == 0, "%s: golden magic", what);
    CHECK(u32_at(h + 8) == 1, "%s: golden version", what);
    CHECK((int32_t)u32_at(h + 12) == refgov_kind(g), "%s: golden kind", what);
    n = u32_at(h + 16);
    count = u32_at(h + 20);
    rec = 8u * n + 40u;
    CHECK(golden->len == 40 + (size_t)count * rec, "%s: golden length", what);
    CHECK(n == refgov_state_len(g) && n <= 64, "%s: n %u vs %u", what, (unsigned)n,
          (unsigned)refgov_state_len(g));
    for (i = 0; i < 16; i++) {
        sprintf(id + 2 * i, "%02x", h[24 + i]);
    }
    CHECK(strcmp(id, refgov_design_id(g)) == 0, "%s: design id %s vs %s", what, id,
          refgov_design_id(g));
    for (k = 0; k < count; k++) {
        const uint8_t *p = h + 40 + (size_t)k * rec;
        refgov_decision d;
        refgov_status s, want_s;
        double r_star;
        int32_t want_status;
        for (i = 0; i < n; i++) {
            x[i] = f64_at(p + 8 * i);
        }
        p += 8 * n;
        r_star = f64_at(p);
        want_status = i32_at(p + 32);
        s = refgov_step(g, x, n, r_star, &d);
        want_s = want_status == 2 ? REFGOV_ERR_INVALID_INPUT : REFGOV_OK;
        if (!(s == want_s && same_bits(d.r, f64_at(p + 8)) && same_bits(d.alpha, f64_at(p + 16)) &&
              same_bits(d.r_opt, f64_at(p + 24)) && d.status == want_status &&
              d.guarantee == i32_at(p + 36) && isfinite(d.r) && isfinite(d.alpha) &&
              isfinite(d.r_opt))) {
            if (mismatches++ < 5) {
                fprintf(stderr,
                        "%s record %u: status %d (want %d), r %.17g (want %.17g), alpha %.17g "
                        "(want %.17g), r_opt %.17g (want %.17g), decision %d/%d (want %d/%d)\n",
                        what, (unsigned)k, s, want_s, d.r, f64_at(p + 8), d.alpha, f64_at(p + 16),
                        d.r_opt, f64_at(p + 24), d.status, d.guarantee, want_status,
                        i32_at(p + 36));
            }
        }
    }
    CHECK(mismatches == 0, "%s: %u of %u golden decisions differ", what, (unsigned)mismatches,
          (unsigned)count);
    return count;
}

/* Replays a golden file of an f32 design with refgov_step_f32: the state and r* rounded to
 * float (as the designer's f32 governor rounds them); the golden decisions are that
 * governor's f32 results widened to double, so they must match bit for bit. */
static void replay_f32(refgov_governor *g, const blob *golden, const char *what) {
    const uint8_t *h = golden->data;
    uint32_t n, count, k, i, mismatches = 0;
    size_t rec;
    float x[64];
    CHECK(golden->len >= 40 && memcmp(h, "RGOVGOLD", 8) == 0, "%s: golden magic", what);
    n = u32_at(h + 16);
    count = u32_at(h + 20);
    rec = 8u * n + 40u;
    CHECK(golden->len == 40 + (size_t)count * rec, "%s: golden length", what);
    CHECK(n == refgov_state_len(g) && n <= 64, "%s: n", what);
    for (k = 0; k < count && n <= 64; k++) {
        const uint8_t *p = h + 40 + (size_t)k * rec;
        refgov_decision_f32 d;
        refgov_status s, want_s;
        int32_t want_status;
        for (i = 0; i < n; i++) {
            x[i] = (float)f64_at(p + 8 * i);
        }
        p += 8 * n;
        want_status = i32_at(p + 32);
        s = refgov_step_f32(g, x, n, (float)f64_at(p), &d);
        want_s = want_status == 2 ? REFGOV_ERR_INVALID_INPUT : REFGOV_OK;
        if (!(s == want_s && same_bits((double)d.r, f64_at(p + 8)) &&
              same_bits((double)d.alpha, f64_at(p + 16)) &&
              same_bits((double)d.r_opt, f64_at(p + 24)) && d.status == want_status &&
              d.guarantee == i32_at(p + 36) && isfinite(d.r) && isfinite(d.alpha) &&
              isfinite(d.r_opt))) {
            if (mismatches++ < 5) {
                fprintf(stderr, "%s record %u: status %d (want %d), r %.9g (want %.9g)\n", what,
                        (unsigned)k, s, want_s, (double)d.r, f64_at(p + 8));
            }
        }
    }
    CHECK(mismatches == 0, "%s: %u of %u golden decisions differ", what, (unsigned)mismatches,
          (unsigned)count);
}

/* An f32 bundle of `refgov design --precision f32`: opens, reports f32, refuses the f64 step
 * with a status (out untouched) and replays its golden vectors through refgov_open and
 * refgov_open_in. */
static void test_golden_f32(const blob *bundle, const blob *golden) {
    refgov_governor *g = NULL;
    refgov_decision d;
    double x64[64] = {0};
    size_t need;
    workspace w;
    CHECK(refgov_open(bundle->data, bundle->len, &g) == REFGOV_OK && g != NULL, "f32: open");
    if (g == NULL) {
        return;
    }
    CHECK(refgov_precision(g) == REFGOV_PRECISION_F32, "f32: precision");
    d.status = -7;
    CHECK(refgov_step(g, x64, refgov_state_len(g), 0.0, &d) == REFGOV_ERR_PRECISION &&
              d.status == -7,
          "f32: refgov_step refuses an f32 governor");
    replay_f32(g, golden, "f32");
    refgov_close(g);
    need = refgov_workspace_size(bundle->data, bundle->len);
    CHECK(need > 0, "f32: workspace size");
    printf("f32: bundle %lu bytes, workspace %lu bytes\n", (unsigned long)bundle->len,
           (unsigned long)need);
    w = workspace_new(need, 16);
    g = NULL;
    CHECK(refgov_open_in(w.mem, need, bundle->data, bundle->len, &g) == REFGOV_OK && g != NULL,
          "f32: open_in");
    if (g != NULL) {
        replay_f32(g, golden, "f32 (open_in)");
    }
    free(w.raw);
}

static void test_golden(const blob *bundle, const blob *golden, const char *what) {
    refgov_governor *g = NULL;
    size_t need;
    workspace w;
    char label[64];
    CHECK(refgov_open(bundle->data, bundle->len, &g) == REFGOV_OK && g != NULL, "%s: open",
          what);
    if (g == NULL) {
        return;
    }
    CHECK(refgov_precision(g) == REFGOV_PRECISION_F64, "%s: precision", what);
    replay(g, golden, what);
    /* After a reset the same sequence gives the same decisions again. */
    CHECK(refgov_reset(g, 0.0) == REFGOV_OK, "%s: reset", what);
    sprintf(label, "%s after reset", what);
    replay(g, golden, label);
    refgov_close(g);

    need = refgov_workspace_size(bundle->data, bundle->len);
    CHECK(need > 0 && need % REFGOV_WORKSPACE_ALIGN == 0, "%s: workspace size %lu", what,
          (unsigned long)need);
    CHECK(need == refgov_workspace_size(bundle->data, bundle->len), "%s: size deterministic",
          what);
    printf("%s: bundle %lu bytes, workspace %lu bytes\n", what, (unsigned long)bundle->len,
           (unsigned long)need);
    w = workspace_new(need, 16);
    g = NULL;
    CHECK(refgov_open_in(w.mem, need, bundle->data, bundle->len, &g) == REFGOV_OK &&
              g == (refgov_governor *)w.mem,
          "%s: open_in", what);
    if (g != NULL) {
        sprintf(label, "%s (open_in)", what);
        replay(g, golden, label);
        refgov_close(g); /* ignored for an open_in governor: must not free w.mem */
        CHECK(refgov_state_len(g) > 0, "%s: close leaves an open_in governor alone", what);
    }
    CHECK(refgov_open_in(w.mem, need - 1, bundle->data, bundle->len, &g) ==
              REFGOV_ERR_WORKSPACE_TOO_SMALL && g == NULL,
          "%s: open_in need - 1", what);
    CHECK(refgov_open_in((unsigned char *)w.mem + 8, need, bundle->data, bundle->len, &g) ==
              REFGOV_ERR_MISALIGNED && g == NULL,
          "%s: open_in misaligned", what);
    free(w.raw);
}

static void test_emitted(const blob *golden) {
    /* The --emit-c export compiled into this program, opened heap-free. */
    refgov_governor *g = NULL;
    size_t need = refgov_workspace_size(refgov_design_bundle, refgov_design_bundle_len);
    workspace w = workspace_new(need, 0);
    CHECK(refgov_design_bundle_len == REFGOV_DESIGN_BUNDLE_LEN, "emit-c length");
    CHECK(refgov_open_in(w.mem, need, refgov_design_bundle, refgov_design_bundle_len, &g) ==
              REFGOV_OK,
          "emit-c: open_in");
    if (g != NULL) {
        CHECK(strcmp(refgov_design_id(g), REFGOV_DESIGN_ID) == 0, "emit-c: design id");
        CHECK(refgov_state_len(g) == REFGOV_DESIGN_N, "emit-c: n");
        CHECK(refgov_kind(g) == REFGOV_DESIGN_KIND, "emit-c: kind");
        replay(g, golden, "emit-c");
    }
    free(w.raw);
}

static void test_statuses(const blob *bundle) {
    refgov_governor *g = NULL;
    refgov_decision d;
    refgov_decision_f32 df;
    double x[4] = {0.0, 0.0, 0.0, 0.0};
    double bad[4] = {0.0, 0.0, 0.0, 0.0};
    float xf[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    workspace zero;
    size_t n;
    int s;

    CHECK(REFGOV_OK == 0, "REFGOV_OK is 0");
    CHECK(refgov_abi_version() == REFGOV_ABI_VERSION, "abi version");
    CHECK(refgov_check_abi(REFGOV_ABI_VERSION) == REFGOV_OK, "abi check");
    CHECK(refgov_check_abi(REFGOV_ABI_VERSION + 1) == REFGOV_ERR_ABI, "abi mismatch");
    CHECK(refgov_selftest_panic() == REFGOV_ERR_PANIC, "panic caught");
    for (s = 0; s < 40; s++) {
        const char *t = refgov_status_str(s);
        CHECK(t != NULL && strlen(t) > 0, "status_str(%d)", s);
    }
    CHECK(strcmp(refgov_status_str(-5), "unknown refgov status") == 0, "unknown status text");

    /* NULL everywhere. */
    CHECK(refgov_open(NULL, bundle->len, &g) == REFGOV_ERR_NULL && g == NULL, "open NULL");
    CHECK(refgov_open(bundle->data, bundle->len, NULL) == REFGOV_ERR_NULL, "open out NULL");
    CHECK(refgov_workspace_size(NULL, 100) == 0, "workspace_size NULL");
    CHECK(refgov_open_in(NULL, 1 << 20, bundle->data, bundle->len, &g) == REFGOV_ERR_NULL,
          "open_in mem NULL");
    refgov_close(NULL);
    CHECK(refgov_state_len(NULL) == 0, "state_len NULL");
    CHECK(refgov_kind(NULL) == 0 && refgov_precision(NULL) == 0, "kind/precision NULL");
    CHECK(strcmp(refgov_design_id(NULL), "") == 0, "design_id NULL");
    CHECK(refgov_step(NULL, x, 4, 0.0, &d) == REFGOV_ERR_NULL, "step g NULL");
    CHECK(refgov_reset(NULL, 0.0) == REFGOV_ERR_NULL, "reset NULL");
    CHECK(refgov_step_f32(NULL, xf, 4, 0.0f, &df) == REFGOV_ERR_NULL, "step_f32 NULL");

    /* Zeroed memory is no governor. */
    zero = workspace_new(4096, 0);
    memset(zero.mem, 0, 4096);
    d.status = -7;
    CHECK(refgov_step((refgov_governor *)zero.mem, x, 4, 0.0, &d) == REFGOV_ERR_BAD_HANDLE &&
              d.status == -7,
          "bad handle step");
    CHECK(refgov_reset((refgov_governor *)zero.mem, 0.0) == REFGOV_ERR_BAD_HANDLE,
          "bad handle reset");
    CHECK(refgov_state_len((refgov_governor *)zero.mem) == 0, "bad handle state_len");
    refgov_close((refgov_governor *)zero.mem);
    free(zero.raw);

    CHECK(refgov_open(bundle->data, bundle->len, &g) == REFGOV_OK, "open");
    if (g == NULL) {
        return;
    }
    n = refgov_state_len(g);
    CHECK(n == 4, "n");
    CHECK(refgov_step(g, x, n, 0.0, &d) == REFGOV_OK, "step ok");
    CHECK(refgov_step(g, x, n, 0.0, NULL) == REFGOV_ERR_NULL, "step out NULL");
    CHECK(refgov_step(g, NULL, n, 0.0, &d) == REFGOV_ERR_NULL && d.status == 2 && isfinite(d.r),
          "step x NULL");
    CHECK(refgov_step(g, x, n - 1, 0.0, &d) == REFGOV_ERR_LENGTH && d.status == 2, "length -1");
    CHECK(refgov_step(g, x, n + 1, 0.0, &d) == REFGOV_ERR_LENGTH && d.status == 2, "length +1");
    CHECK(refgov_step(g, x, (size_t)-1, 0.0, &d) == REFGOV_ERR_LENGTH, "length SIZE_MAX");
    bad[1] = NAN;
    CHECK(refgov_step(g, bad, n, 0.0, &d) == REFGOV_ERR_INVALID_INPUT && d.status == 2 &&
              isfinite(d.r) && isfinite(d.alpha) && isfinite(d.r_opt),
          "NaN state");
    bad[1] = INFINITY;
    CHECK(refgov_step(g, bad, n, 0.0, &d) == REFGOV_ERR_INVALID_INPUT, "inf state");
    bad[1] = 1e200;
    CHECK(refgov_step(g, bad, n, 0.0, &d) == REFGOV_ERR_INVALID_INPUT, "huge state");
    CHECK(refgov_step(g, x, n, NAN, &d) == REFGOV_ERR_INVALID_INPUT, "NaN r_star");
    CHECK(refgov_step(g, x, n, -INFINITY, &d) == REFGOV_ERR_INVALID_INPUT, "inf r_star");
    CHECK(refgov_reset(g, NAN) == REFGOV_ERR_INVALID_INPUT, "reset NaN");
    CHECK(refgov_reset(g, 1e-3) == REFGOV_OK, "reset");
    df.status = -7;
    CHECK(refgov_step_f32(g, xf, n, 0.0f, &df) == REFGOV_ERR_PRECISION && df.status == -7,
          "f32 step on an f64 governor");
    CHECK(refgov_step_f32(g, xf, n, 0.0f, NULL) == REFGOV_ERR_NULL, "step_f32 out NULL");
    refgov_close(g);
}

static void test_bad_bundles(const char *dir) {
    char path[4096];
    char name[256];
    int want, cases = 0;
    FILE *manifest;
    sprintf(path, "%s/manifest.txt", dir);
    manifest = fopen(path, "r");
    CHECK(manifest != NULL, "bad-bundle manifest %s", path);
    if (manifest == NULL) {
        return;
    }
    while (fscanf(manifest, "%d %255s", &want, name) == 2) {
        blob b;
        refgov_governor *g = (refgov_governor *)&cases; /* must be overwritten with NULL */
        workspace w = workspace_new(1 << 20, 0);
        int s;
        sprintf(path, "%s/%s.bundle", dir, name);
        b = read_file(path);
        s = refgov_open(b.len > 0 ? b.data : (const uint8_t *)"", b.len, &g);
        CHECK(s == want && g == NULL, "bad bundle %s: status %d (%s), want %d", name, s,
              refgov_status_str(s), want);
        CHECK(refgov_workspace_size(b.data, b.len) == 0, "bad bundle %s: workspace size", name);
        s = refgov_open_in(w.mem, 1 << 20, b.data, b.len, &g);
        CHECK(s == want && g == NULL, "bad bundle %s (open_in): status %d, want %d", name, s,
              want);
        free(w.raw);
        free(b.data);
        cases++;
    }
    fclose(manifest);
    CHECK(cases >= 18, "bad-bundle cases: %d", cases);
}

int main(int argc, char **argv) {
    blob sb, sg, cb, cg;
    if (argc != 6 && argc != 8) {
        fprintf(stderr,
                "usage: test_capi SCALAR.bundle SCALAR.golden COMMAND.bundle COMMAND.golden "
                "BADDIR [F32.bundle F32.golden]\n");
        return 2;
    }
    if (refgov_check_abi(REFGOV_ABI_VERSION) != REFGOV_OK) {
        fprintf(stderr, "library ABI %u, header ABI %u\n", (unsigned)refgov_abi_version(),
                (unsigned)REFGOV_ABI_VERSION);
        return 1;
    }
    sb = read_file(argv[1]);
    sg = read_file(argv[2]);
    cb = read_file(argv[3]);
    cg = read_file(argv[4]);
    test_golden(&sb, &sg, "scalar");
    test_golden(&cb, &cg, "command");
    test_emitted(&sg);
    test_statuses(&sb);
    test_bad_bundles(argv[5]);
    if (argc == 8) {
        blob fb = read_file(argv[6]), fg = read_file(argv[7]);
        test_golden_f32(&fb, &fg);
        free(fb.data);
        free(fg.data);
    }
    free(sb.data);
    free(sg.data);
    free(cb.data);
    free(cg.data);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
