/*
 * arfic_ctrl_harness.c: drives an exported controller for arfic's tests and benchmark (not part of an
 * export).  Compiled with the export into a shared library (ctypes) or, with -DARFIC_HARNESS_MAIN,
 * into a program that reads the inputs from a file (the sanitizer test).
 */
#define _POSIX_C_SOURCE 199309L
#include <time.h>
#include "arfic_ctrl.h"

long arfic_harness_state_size(void) { return (long)sizeof(arfic_ctrl_state); }

/* n periods; the state reset every `episode` periods (its slots saved to s_end first, one row each). */
void arfic_harness_run(arfic_ctrl_state *st, long n, long episode, const double *meas, const double *ref,
                       double *u, double *diag, double *s_end)
{
    long k, e = 0, i;
    for (k = 0; k < n; k++) {
        u[k] = arfic_ctrl_step(st, meas + ARFIC_CTRL_N_MEAS * k, ref + ARFIC_CTRL_N_REF * k,
                               diag + ARFIC_CTRL_N_DIAG * k);
        if ((k + 1) % episode == 0 || k + 1 == n) {
            for (i = 0; i < ARFIC_CTRL_N_STATE; i++)
                s_end[ARFIC_CTRL_N_STATE * e + i] = st->s[i];
            e++;
            arfic_ctrl_reset(st);
        }
    }
}

long long arfic_harness_now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + (long long)ts.tv_nsec;
}

/* The cost of the clock itself: n pairs of reads back to back [ns]. */
void arfic_harness_clock_pairs(long n, long long *ns)
{
    long k;
    for (k = 0; k < n; k++) {
        const long long t0 = arfic_harness_now_ns();
        ns[k] = arfic_harness_now_ns() - t0;
    }
}

/* The time of each of n steps [ns] (one clock read before and after each). */
void arfic_harness_time(arfic_ctrl_state *st, long n, const double *meas, const double *ref, double *diag,
                        long long *ns)
{
    long k;
    for (k = 0; k < n; k++) {
        const long long t0 = arfic_harness_now_ns();
        (void)arfic_ctrl_step(st, meas + ARFIC_CTRL_N_MEAS * k, ref + ARFIC_CTRL_N_REF * k, diag);
        ns[k] = arfic_harness_now_ns() - t0;
    }
}

#ifdef ARFIC_HARNESS_MAIN
#include <stdio.h>
#include <stdlib.h>

/* harness IN OUT N EPISODE: IN holds N rows of meas then N rows of ref (float64); OUT gets u, diag, s_end. */
int main(int argc, char **argv)
{
    long n, episode, n_ep;
    double *meas, *ref, *u, *diag, *s_end;
    arfic_ctrl_state st;
    FILE *f;
    int ok;
    if (argc != 5)
        return 2;
    n = atol(argv[3]), episode = atol(argv[4]);
    if (n < 1 || episode < 1)
        return 2;
    n_ep = (n + episode - 1) / episode;
    meas = malloc(sizeof(double) * ARFIC_CTRL_N_MEAS * n);
    ref = malloc(sizeof(double) * ARFIC_CTRL_N_REF * n);
    u = malloc(sizeof(double) * n);
    diag = malloc(sizeof(double) * ARFIC_CTRL_N_DIAG * n);
    s_end = malloc(sizeof(double) * ARFIC_CTRL_N_STATE * n_ep);
    if (!meas || !ref || !u || !diag || !s_end)
        return 3;
    f = fopen(argv[1], "rb");
    if (!f)
        return 4;
    ok = fread(meas, sizeof(double), ARFIC_CTRL_N_MEAS * n, f) == (size_t)(ARFIC_CTRL_N_MEAS * n)
         && fread(ref, sizeof(double), ARFIC_CTRL_N_REF * n, f) == (size_t)(ARFIC_CTRL_N_REF * n);
    fclose(f);
    if (!ok)
        return 5;
    arfic_ctrl_init(&st, NULL);
    arfic_harness_run(&st, n, episode, meas, ref, u, diag, s_end);
    f = fopen(argv[2], "wb");
    if (!f)
        return 6;
    ok = fwrite(u, sizeof(double), n, f) == (size_t)n
         && fwrite(diag, sizeof(double), ARFIC_CTRL_N_DIAG * n, f) == (size_t)(ARFIC_CTRL_N_DIAG * n)
         && fwrite(s_end, sizeof(double), ARFIC_CTRL_N_STATE * n_ep, f) == (size_t)(ARFIC_CTRL_N_STATE * n_ep);
    fclose(f);
    free(meas), free(ref), free(u), free(diag), free(s_end);
    return ok ? 0 : 7;
}
#endif
