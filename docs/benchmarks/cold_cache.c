/* Does this machine keep a loop's memory in the caches while the loop sleeps?
 *
 * The 100 Hz firmware sleeps ~9.5 ms before each tick. What the tick then costs depends on how
 * much of the memory it touched last time is still cached: on a dedicated core nearly all of it,
 * on a shared VM perhaps none. This probe answers for the machine it runs on, without Python in
 * the way: a pointer chase through W bytes (one dependent load per 64-byte line, in a random
 * order, so neither the prefetcher nor the out-of-order core hides a miss), timed back to back
 * (the lines are cached), after a sleep, and after a busy wait of the same length.
 *
 *   gcc -O2 -o cold_cache docs/benchmarks/cold_cache.c
 *   for w in 16384 65536 262144 1048576; do for m in 0 1 2; do ./cold_cache $w $m 0.0095 300; done; done
 *
 * args: W (bytes), mode (0 back to back, 1 sleep, 2 busy wait), gap (s), passes.
 * Prints the p50 and p90 of one pass in microseconds; p50 / W * 64 is the cost of a line. See
 * docs/benchmarks.md, "2026-12-24 (16:00-18:00 UTC)".
 */
#define _GNU_SOURCE
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now_s(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

int main(int argc, char **argv) {
    if (argc != 5) {
        fprintf(stderr, "usage: %s BYTES MODE(0|1|2) GAP_S PASSES\n", argv[0]);
        return 2;
    }
    size_t bytes = strtoul(argv[1], NULL, 10);
    int mode = atoi(argv[2]);
    double gap_s = atof(argv[3]);
    int passes = atoi(argv[4]);
    size_t lines = bytes / 64;
    if (lines < 2 || passes < 1 || mode < 0 || mode > 2 || gap_s < 0) {
        fprintf(stderr, "%s: BYTES >= 128, MODE 0|1|2, GAP_S >= 0, PASSES >= 1\n", argv[0]);
        return 2;
    }
    size_t *next = aligned_alloc(64, lines * 64); /* next[8 * i]: the line after line i */
    size_t *order = malloc(lines * sizeof *order);
    double *us = malloc(passes * sizeof *us);
    if (!next || !order || !us) {
        fprintf(stderr, "%s: out of memory\n", argv[0]);
        return 1;
    }
    for (size_t i = 0; i < lines; i++) order[i] = i;
    srand(1);
    for (size_t i = lines - 1; i > 0; i--) { /* a random cycle through every line */
        size_t j = (size_t)rand() % (i + 1), t = order[i];
        order[i] = order[j];
        order[j] = t;
    }
    for (size_t i = 0; i < lines; i++) next[order[i] * 8] = order[(i + 1) % lines] * 8;
    volatile size_t sink = 0;
    for (int k = 0; k < passes; k++) {
        if (mode == 1) {
            struct timespec s = {(time_t)gap_s, (long)((gap_s - (time_t)gap_s) * 1e9)};
            nanosleep(&s, NULL);
        } else if (mode == 2) {
            double end = now_s() + gap_s;
            while (now_s() < end) {
            }
        }
        double t0 = now_s();
        size_t p = 0;
        for (size_t i = 0; i < lines; i++) p = next[p];
        sink += p;
        us[k] = (now_s() - t0) * 1e6;
    }
    qsort(us, passes, sizeof *us, by_value);
    printf("W=%zu KB mode=%s gap=%g s: p50 %.2f us (%.1f ns a line), p90 %.2f us\n", bytes / 1024,
           mode == 0 ? "back-to-back" : mode == 1 ? "sleep" : "busy-wait", mode ? gap_s : 0.0, us[passes / 2],
           us[passes / 2] * 1e3 / lines, us[passes * 9 / 10]);
    return 0;
}
