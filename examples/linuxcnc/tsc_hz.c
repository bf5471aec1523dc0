/* Prints the rate of the CPU time-stamp counter [Hz], measured against CLOCK_MONOTONIC over
 * 200 ms. LinuxCNC's uspace RTAPI times HAL threads and functions (show thread, *.tmax) with
 * rtapi_get_clocks(), which is the TSC on x86, so run.sh needs this rate to report ns. On
 * other architectures rtapi_get_clocks() counts nanoseconds and this prints 1e9. */
#define _POSIX_C_SOURCE 199309L
#include <stdint.h>
#include <stdio.h>
#include <time.h>
#if defined(__x86_64__) || defined(__i386__)
#include <x86intrin.h>
#endif

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int main(void) {
#if defined(__x86_64__) || defined(__i386__)
    double t0 = now_s(), t1;
    uint64_t c0 = __rdtsc(), c1;
    do {
        t1 = now_s();
    } while (t1 - t0 < 0.2);
    c1 = __rdtsc();
    printf("%.6e\n", (double)(c1 - c0) / (t1 - t0));
#else
    printf("1e9\n");
#endif
    return 0;
}
