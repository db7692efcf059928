/* rt_loop.c: an exported arfic controller at 1 kHz on absolute deadlines, a starting point for a lab.
 *
 *   arfic export c SCENARIO --out ctrl          # the controller: arfic_ctrl.h, .c, the parameters
 *   cc -std=c99 -O2 -ffp-contract=off -Ictrl rt_loop.c ctrl/arfic_ctrl.c ctrl/arfic_ctrl_params.c -lm -o rt_loop
 *   ./rt_loop SECONDS [LOG.csv]
 *
 * Replace read_measurements(), reference() and write_valve() below with your DAQ.  Built with
 * -DARFIC_SIMULATED_RIG they talk to the scenario's plant exported as C (arfic export plant SCENARIO
 * --out plant; add -DARFIC_SIMULATED_RIG -Iplant plant/arfic_plant.c plant/arfic_plant_params.c and, for a
 * constant velocity command, -DARFIC_REF_VELOCITY=0.02), so the program runs on a desk.
 *
 * Each period starts at an absolute deadline start + k T on CLOCK_MONOTONIC (clock_nanosleep with
 * TIMER_ABSTIME), so lateness does not accumulate.  The controller's time base is k T (its own sample
 * clock), not the wall clock.  For hard real time run it on a PREEMPT_RT kernel under SCHED_FIFO
 * (e.g. chrt -f 80 ./rt_loop 10); the memory is locked when the process may (mlockall).
 */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <sys/mman.h>
#include <time.h>

#include "arfic_ctrl.h"

#ifdef ARFIC_SIMULATED_RIG
#include "arfic_plant.h"

/* The simulated rig: the exported plant, ideal sensors, the scenario's load and disturbance schedules. */
typedef struct {
    arfic_plant_params prm;
    double x[ARFIC_PLANT_N_STATE], exo[ARFIC_PLANT_N_EXO];
    int event;
} daq;

static int daq_open(daq *d)
{
    arfic_plant_scenario(&d->prm);
    arfic_plant_init(&d->prm, d->x);
    d->event = ARFIC_PLANT_OK;
    return 0;
}

static int read_measurements(daq *d, double t, double meas[ARFIC_CTRL_N_MEAS])
{
    arfic_plant_exogenous(&d->prm, t, d->exo);
    meas[ARFIC_CTRL_MEAS_X_P] = d->x[0];
    meas[ARFIC_CTRL_MEAS_V] = d->x[1];
    meas[ARFIC_CTRL_MEAS_P1] = d->x[2];
    meas[ARFIC_CTRL_MEAS_P2] = d->x[3];
    meas[ARFIC_CTRL_MEAS_F_L] = arfic_plant_load_force(&d->prm, d->x, d->exo);
    return d->event == ARFIC_PLANT_OK ? 0 : -1;
}

static void write_valve(daq *d, double u)
{
    /* the rig moves for one period under u while the loop sleeps */
    if (d->event == ARFIC_PLANT_OK)
        d->event = arfic_plant_period(&d->prm, d->x, u, d->exo);
}
#else
/* Your DAQ: open the boards, read the sensors (SI units: m, m/s, Pa, Pa, N), write the servo amplifier. */
typedef struct {
    int unused;
} daq;

static int daq_open(daq *d)
{
    d->unused = 0;
    return 0;
}

static int read_measurements(daq *d, double t, double meas[ARFIC_CTRL_N_MEAS])
{
    (void)d;
    (void)t;
    meas[ARFIC_CTRL_MEAS_X_P] = NAN; /* a missing value: the controller latches its fault, u = u_safe */
    meas[ARFIC_CTRL_MEAS_V] = NAN;
    meas[ARFIC_CTRL_MEAS_P1] = NAN;
    meas[ARFIC_CTRL_MEAS_P2] = NAN;
    meas[ARFIC_CTRL_MEAS_F_L] = NAN;
    return 0; /* return -1 to stop the loop */
}

static void write_valve(daq *d, double u)
{
    (void)d;
    (void)u; /* the valve voltage [V], within +-u_max */
}
#endif

#ifndef ARFIC_REF_VELOCITY
#define ARFIC_REF_VELOCITY 0.0 /* m/s */
#endif

/* The reference: desired velocity [m/s] and its first two derivatives at t [s]. Replace with yours. */
static void reference(double t, double ref[ARFIC_CTRL_N_REF])
{
    (void)t;
    ref[ARFIC_CTRL_REF_XD_DOT] = ARFIC_REF_VELOCITY;
    ref[ARFIC_CTRL_REF_XD_DDOT] = 0.0;
    ref[ARFIC_CTRL_REF_XD_DDDOT] = 0.0;
}

static double seconds(const struct timespec *a, const struct timespec *b) /* a - b */
{
    return (double)(a->tv_sec - b->tv_sec) + 1e-9 * (double)(a->tv_nsec - b->tv_nsec);
}

int main(int argc, char **argv)
{
    const double T = ARFIC_CTRL_DT; /* control period [s] */
    const long T_ns = (long)(T * 1e9 + 0.5);
    double duration = argc > 1 ? atof(argv[1]) : 1.0, late, late_max = 0.0, u;
    double meas[ARFIC_CTRL_N_MEAS], ref[ARFIC_CTRL_N_REF], diag[ARFIC_CTRL_N_DIAG];
    long long k, n = (long long)(duration / T + 0.5), late_100us = 0, overruns = 0;
    struct timespec start, next, now;
    arfic_ctrl_state st;
    FILE *log = argc > 2 ? fopen(argv[2], "w") : NULL;
    daq d;
    int rc = 0;

    if (argc > 2 && !log) {
        perror(argv[2]);
        return 1;
    }
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
        fprintf(stderr, "rt_loop: note: memory not locked (%s)\n", errno == EPERM ? "no permission" : "mlockall");
    if (daq_open(&d) != 0)
        return 1;
    arfic_ctrl_init(&st, NULL);
    if (log)
        fprintf(log, "t,x_p,v,P1,P2,F_L,u,fault,late_s\n");
    clock_gettime(CLOCK_MONOTONIC, &start);
    next = start;
    for (k = 0; k < n; k++) {
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL) == EINTR)
            ;
        clock_gettime(CLOCK_MONOTONIC, &now);
        late = seconds(&now, &next);
        late_max = late > late_max ? late : late_max;
        late_100us += late > 100e-6;
        overruns += late > T;
        meas[ARFIC_CTRL_MEAS_T] = (double)k * T;
        if (read_measurements(&d, meas[ARFIC_CTRL_MEAS_T], meas) != 0) {
            fprintf(stderr, "rt_loop: the DAQ stopped the loop at t = %.6f s\n", meas[ARFIC_CTRL_MEAS_T]);
            rc = 3;
            break;
        }
        reference(meas[ARFIC_CTRL_MEAS_T], ref);
        u = arfic_ctrl_step(&st, meas, ref, diag);
        write_valve(&d, u);
        if (log)
            fprintf(log, "%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%.17g,%d,%.3e\n", meas[ARFIC_CTRL_MEAS_T],
                    meas[ARFIC_CTRL_MEAS_X_P], meas[ARFIC_CTRL_MEAS_V], meas[ARFIC_CTRL_MEAS_P1],
                    meas[ARFIC_CTRL_MEAS_P2], meas[ARFIC_CTRL_MEAS_F_L], u, arfic_ctrl_fault(&st), late);
        next.tv_nsec += T_ns; /* the next absolute deadline */
        while (next.tv_nsec >= 1000000000L) {
            next.tv_nsec -= 1000000000L;
            next.tv_sec++;
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &now);
    fprintf(stderr, "rt_loop: periods %lld in %.3f s, late > 100 us: %lld, overruns (late > %.3g ms): %lld, "
            "max lateness %.1f us, fault %d\n", k, seconds(&now, &start), late_100us, T * 1e3, overruns,
            late_max * 1e6, arfic_ctrl_fault(&st));
    if (log)
        fclose(log);
    return rc;
}
