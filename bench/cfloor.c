/*
 * The machine's C timing floor (compiled by bench/cfloor.py at bench time with gcc).
 *
 *   cfloor busy SECONDS PERIOD_S      busy-poll CLOCK_MONOTONIC, report the gaps
 *   cfloor sleep SECONDS PERIOD_S     clock_nanosleep(TIMER_ABSTIME) to each tick, report lateness
 *   cfloor watch SECONDS PERIOD_S THRESHOLD_S
 *                                     the sleep loop alongside a run (until SECONDS or SIGTERM/SIGINT):
 *                                     also lists every tick woken more than THRESHOLD_S late, with its
 *                                     CLOCK_MONOTONIC time, so a run's missed periods can be matched
 *                                     against the moments the machine itself was not available
 *
 * Prints one JSON object on stdout. No allocation inside the timed loop (arrays sized up front).
 *
 * busy: gaps between consecutive clock reads longer than 0.25 ms are stored; the report gives
 *   counts over 0.5 / 1 / 2 / 10 ms, the largest, and the share of PERIOD_S grid periods that a
 *   gap longer than half a period overlaps (what a loop that needs half its period would lose).
 * sleep: the wake-up lateness (actual wake-up - tick) of every tick: p50 / p99 / max and the share
 *   of ticks woken more than 0.5 ms, 1 ms and one period late.
 */
#define _GNU_SOURCE
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <signal.h>
#include <time.h>

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double pct(double *sorted, long n, double q) {
    if (n <= 0) return -1.0;
    long i = (long)(q / 100.0 * (double)(n - 1) + 0.5);
    return sorted[i];
}

static volatile sig_atomic_t stop_requested = 0;

static void on_stop(int sig) {
    (void)sig;
    stop_requested = 1;
}

/* Sleep (clock_nanosleep, TIMER_ABSTIME) to each of at most `cap` ticks of `period`, until
 * stop_requested; late[k] = wake-up - tick. Ticks woken more than `threshold` late are also listed
 * (tick time, lateness) in late_at / late_len, at most late_cap of them. Returns the ticks slept. */
static long sleep_to_ticks(double period, long cap, double *late, double threshold, double *late_at,
                           double *late_len, long late_cap, long *nlate) {
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    long step_ns = (long)(period * 1e9 + 0.5), ticks = 0;
    while (ticks < cap && !stop_requested) {
        next.tv_nsec += step_ns;
        while (next.tv_nsec >= 1000000000L) { next.tv_nsec -= 1000000000L; next.tv_sec++; }
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL) != 0 && !stop_requested) {}
        if (stop_requested) break;
        double tick = (double)next.tv_sec + 1e-9 * (double)next.tv_nsec;
        double l = now_s() - tick;
        late[ticks++] = l;
        if (l > threshold && *nlate < late_cap) {
            late_at[*nlate] = tick;
            late_len[*nlate] = l;
            (*nlate)++;
        }
    }
    return ticks;
}

static long count_over(const double *values, long n, double limit) {
    long count = 0;
    for (long k = 0; k < n; k++) count += values[k] > limit;
    return count;
}

static int busy(double seconds, double period) {
    long cap = 2000000, n = 0;
    double *at = malloc(sizeof(double) * cap), *len = malloc(sizeof(double) * cap);
    if (!at || !len) return 1;
    double start = now_s(), last = start, end = start + seconds;
    while (last < end) {
        double t = now_s();
        if (t - last > 0.00025 && n < cap) {
            at[n] = last - start;
            len[n] = t - last;
            n++;
        }
        last = t;
    }
    long over05 = 0, over1 = 0, over2 = 0, over10 = 0;
    double maxgap = 0.0, lost = 0.0;
    long periods = (long)(seconds / period);
    char *hit = calloc((size_t)periods + 2, 1);
    long hits = 0;
    for (long i = 0; i < n; i++) {
        double g = len[i];
        if (g > 0.0005) { over05++; lost += g; }
        if (g > 0.001) over1++;
        if (g > 0.002) over2++;
        if (g > 0.010) over10++;
        if (g > maxgap) maxgap = g;
        if (g > 0.5 * period) {
            long a = (long)(at[i] / period), b = (long)((at[i] + g) / period);
            for (long k = a; k <= b && k <= periods; k++) {
                if (!hit[k]) { hit[k] = 1; hits++; }
            }
        }
    }
    printf("{\"mode\": \"busy\", \"seconds\": %.3f, \"period_s\": %.6f, \"gaps_over_0_5ms\": %ld, "
           "\"gaps_over_1ms\": %ld, \"gaps_over_2ms\": %ld, \"gaps_over_10ms\": %ld, \"max_gap_ms\": %.3f, "
           "\"lost_fraction\": %.6f, \"periods\": %ld, \"periods_hit\": %ld, \"periods_hit_pct\": %.4f}\n",
           seconds, period, over05, over1, over2, over10, 1e3 * maxgap, lost / seconds, periods, hits,
           periods > 0 ? 100.0 * (double)hits / (double)periods : 0.0);
    free(at); free(len); free(hit);
    return 0;
}

static int sleeper(double seconds, double period) {
    long ticks = (long)(seconds / period);
    if (ticks < 1) ticks = 1;
    double *late = malloc(sizeof(double) * ticks);
    if (!late) return 1;
    long listed = 0;  // nothing is listed: no tick is 1e9 s late
    ticks = sleep_to_ticks(period, ticks, late, 1e9, NULL, NULL, 0, &listed);
    long over05 = count_over(late, ticks, 0.0005), over1 = count_over(late, ticks, 0.001),
         over_period = count_over(late, ticks, period);
    qsort(late, (size_t)ticks, sizeof(double), cmp_double);
    printf("{\"mode\": \"sleep\", \"seconds\": %.3f, \"period_s\": %.6f, \"ticks\": %ld, \"late_p50_us\": %.1f, "
           "\"late_p99_us\": %.1f, \"late_max_us\": %.1f, \"late_over_0_5ms_pct\": %.4f, "
           "\"late_over_1ms_pct\": %.4f, \"late_over_period_pct\": %.4f}\n",
           seconds, period, ticks, 1e6 * pct(late, ticks, 50), 1e6 * pct(late, ticks, 99),
           1e6 * late[ticks - 1], 100.0 * over05 / ticks, 100.0 * over1 / ticks, 100.0 * over_period / ticks);
    free(late);
    return 0;
}

static int watcher(double seconds, double period, double threshold) {
    long cap = (long)(seconds / period) + 1, ticks, nlate = 0, late_cap = 100000;
    double *late = malloc(sizeof(double) * cap), *late_at = malloc(sizeof(double) * late_cap),
           *late_len = malloc(sizeof(double) * late_cap);
    if (!late || !late_at || !late_len) return 1;
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_stop;
    sigaction(SIGTERM, &sa, NULL);
    sigaction(SIGINT, &sa, NULL);
    ticks = sleep_to_ticks(period, cap, late, threshold, late_at, late_len, late_cap, &nlate);
    long over_period = count_over(late, ticks, period), over_threshold = count_over(late, ticks, threshold);
    qsort(late, (size_t)ticks, sizeof(double), cmp_double);
    printf("{\"mode\": \"watch\", \"period_s\": %.6f, \"threshold_s\": %.6f, \"ticks\": %ld, "
           "\"late_p50_us\": %.1f, \"late_p99_us\": %.1f, \"late_max_us\": %.1f, \"late_over_threshold\": %ld, "
           "\"late_over_period_pct\": %.4f, \"late\": [",
           period, threshold, ticks, 1e6 * pct(late, ticks, 50), 1e6 * pct(late, ticks, 99),
           ticks > 0 ? 1e6 * late[ticks - 1] : -1.0, over_threshold,
           ticks > 0 ? 100.0 * over_period / ticks : 0.0);
    for (long i = 0; i < nlate; i++) printf("%s[%.6f, %.6f]", i ? ", " : "", late_at[i], late_len[i]);
    printf("]}\n");
    free(late); free(late_at); free(late_len);
    return 0;
}

int main(int argc, char **argv) {
    if (argc == 5 && strcmp(argv[1], "watch") == 0) {
        double seconds = atof(argv[2]), period = atof(argv[3]), threshold = atof(argv[4]);
        if (seconds <= 0 || period <= 0 || threshold < 0) {
            fprintf(stderr, "SECONDS and PERIOD_S must be positive, THRESHOLD_S >= 0\n");
            return 2;
        }
        return watcher(seconds, period, threshold);
    }
    if (argc != 4) {
        fprintf(stderr, "usage: %s busy|sleep SECONDS PERIOD_S | watch SECONDS PERIOD_S THRESHOLD_S\n", argv[0]);
        return 2;
    }
    double seconds = atof(argv[2]), period = atof(argv[3]);
    if (seconds <= 0 || period <= 0) {
        fprintf(stderr, "SECONDS and PERIOD_S must be positive\n");
        return 2;
    }
    if (strcmp(argv[1], "busy") == 0) return busy(seconds, period);
    if (strcmp(argv[1], "sleep") == 0) return sleeper(seconds, period);
    fprintf(stderr, "unknown mode %s\n", argv[1]);
    return 2;
}
