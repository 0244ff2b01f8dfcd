/* The bare reference loop of bench/loop_latency.sh: 500 Hz on CLOCK_MONOTONIC with
 * absolute deadlines, as kraken-ctl's, doing no work; it sleeps until each deadline
 * ("sleep") or until SPIN_US before it and then spins on the clock ("hybrid"). It prints
 * the wake-up lateness quantiles in the form kraken-ctl's summary uses. With
 * DMA_LATENCY=1 in the environment it holds /dev/cpu_dma_latency at 0 while it runs, as
 * cyclictest and kraken-ctl ([loop] cpu_dma_latency) do.
 *
 *   [DMA_LATENCY=1] reference sleep|hybrid SECONDS [SPIN_US]
 */
#define _GNU_SOURCE
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <fcntl.h>
#include <sys/prctl.h>
#include <time.h>
#include <unistd.h>

static uint64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000ull + (uint64_t)t.tv_nsec;
}

static void sleep_until(uint64_t ns) {
    struct timespec t = {.tv_sec = (time_t)(ns / 1000000000ull), .tv_nsec = (long)(ns % 1000000000ull)};
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &t, NULL);
}

static int cmp(const void *a, const void *b) {
    uint64_t x = *(const uint64_t *)a, y = *(const uint64_t *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    if (argc < 3 || (strcmp(argv[1], "sleep") && strcmp(argv[1], "hybrid"))) {
        fprintf(stderr, "usage: %s sleep|hybrid SECONDS [SPIN_US]\n", argv[0]);
        return 2;
    }
    int hybrid = !strcmp(argv[1], "hybrid");
    double seconds = atof(argv[2]);
    uint64_t spin = (uint64_t)((argc > 3 ? atof(argv[3]) : 450.0) * 1000.0);
    const uint64_t period = 2000000;
    size_t n = (size_t)(seconds * 500.0);
    uint64_t *late = calloc(n, sizeof *late);
    if (!late || n == 0) return 1;
    mlockall(MCL_CURRENT | MCL_FUTURE);
    prctl(PR_SET_TIMERSLACK, 1, 0, 0, 0);
    int dma = -1; /* held open until exit */
    const char *want_dma = getenv("DMA_LATENCY");
    if (want_dma && !strcmp(want_dma, "1")) {
        int32_t zero = 0;
        dma = open("/dev/cpu_dma_latency", O_WRONLY);
        if (dma < 0 || write(dma, &zero, sizeof zero) != sizeof zero) {
            fprintf(stderr, "reference: /dev/cpu_dma_latency not held\n");
            dma = -1;
        }
    }
    struct sched_param p = {.sched_priority = 50};
    int fifo = sched_setscheduler(0, SCHED_FIFO, &p) == 0;
    uint64_t next = now_ns() + period, spun = 0, start = now_ns();
    for (size_t k = 0; k < n; k++) {
        if (hybrid) {
            sleep_until(next - spin);
            uint64_t from = now_ns(), t = from;
            while (t < next) t = now_ns();
            spun += t - from;
        } else {
            sleep_until(next);
        }
        uint64_t t = now_ns();
        late[k] = t > next ? t - next : 0;
        next += period;
        while (next < t) next += period; /* skipped periods */
    }
    double elapsed = (double)(now_ns() - start);
    qsort(late, n, sizeof *late, cmp);
    /* Quantiles as kraken-ctl's histogram gives them: the upper edge of a 1 us bucket. */
#define EDGE(x) ((unsigned long long)((x) / 1000 + 1))
    printf("reference %s%s at %s: p50 %llu us, p99 %llu us, p99.9 %llu us, max %.1f us (%zu samples)", argv[1],
           dma >= 0 ? " (cpu_dma_latency 0)" : "", fifo ? "SCHED_FIFO" : "normal priority", EDGE(late[n / 2]), EDGE(late[(size_t)(n * 0.99)]),
           EDGE(late[(size_t)(n * 0.999)]), late[n - 1] / 1e3, n);
    if (hybrid) printf("; spin %.1f %% of a core", 100.0 * (double)spun / elapsed);
    printf("\n");
    free(late);
    return 0;
}
