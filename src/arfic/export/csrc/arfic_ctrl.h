/*
 * arfic_ctrl.h: an arfic controller as a self-contained C99 library (written by `arfic export c`).
 *
 * One scenario's controller (kind, gains, nominal model, safety shell) in four files:
 *   arfic_ctrl.h          this interface (the same for every scenario and kind)
 *   arfic_ctrl_config.h   generated: the kind, the array sizes and the slot numbers of meas/ref/diag
 *   arfic_ctrl_params.c   generated: the scenario's parameters, initial state and fuzzy system
 *   arfic_ctrl.c          generated: the safety shell (plausibility, fault latch, limits) and the
 *                         control law, translated from arfic's compiled kernels
 * No allocation, no variable outside the caller's struct (the parameters are one read-only constant),
 * nothing beyond <math.h>.  Build with
 *   cc -std=c99 -O2 -ffp-contract=off -c arfic_ctrl.c arfic_ctrl_params.c     (link with -lm)
 * (-ffp-contract=off: no fused multiply-add, so the output equals arfic's simulator bit for bit).
 *
 * Units are SI throughout.  Arrays (indices in arfic_ctrl_config.h):
 *   meas[ARFIC_CTRL_N_MEAS]  t [s], x_p [m], v [m/s], P1 [Pa], P2 [Pa], F_L [N]
 *   ref[ARFIC_CTRL_N_REF]    desired velocity xd_dot [m/s] and its derivatives xd_ddot [m/s^2],
 *                            xd_dddot [m/s^3]
 *   diag[ARFIC_CTRL_N_DIAG]  written by each step: xs_dot [m/s], xs_ddot [m/s^2], xs_dddot [m/s^3]
 *                            (the regulated command), theta1 [1/kg], theta2 [N/kg], theta3 [Pa]
 *                            (estimates), fault (1 = latched), u_raw [V] (before the limit),
 *                            FL_dot [N/s], m_c [kg], b_c [N*s/m], z1 [m/s]; NaN where the kind
 *                            does not compute a slot.
 * A non-finite sample latches the fault at once (unless the scenario says nonfinite = "replace"),
 * an implausible one (outside its range, or moving faster than its rate limit) is replaced by the
 * channel's last good value, and n_bad of them in a row latch the fault; a non-finite reference or
 * output latches too.  Once latched the step returns u_safe until arfic_ctrl_reset().
 */
#ifndef ARFIC_CTRL_H
#define ARFIC_CTRL_H

#include "arfic_ctrl_config.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The compiled law of each built-in kind (ARFIC_CTRL_KERNEL in arfic_ctrl_config.h). */
#define ARFIC_CTRL_KERNEL_CUSTOM 0     /* a kind registered outside arfic (its kernel translated the same way) */
#define ARFIC_CTRL_KERNEL_OPEN_LOOP 1  /* open_loop: a valve-voltage schedule */
#define ARFIC_CTRL_KERNEL_PI 2         /* pi: PI with flow feed-forward */
#define ARFIC_CTRL_KERNEL_ARC 3        /* arc, drc: adaptive robust control (law "robust" or "paper") */
#define ARFIC_CTRL_KERNEL_ARFIC 4      /* arfic, fixed_impedance: impedance layer + ARC */

/* Everything one controller needs that does not change while it runs (read-only). */
typedef struct arfic_ctrl_params {
    double p[ARFIC_CTRL_N_PARAMS];     /* parameter slots (arfic's CTRL_P, then the kind's) */
    double fuzzy[ARFIC_CTRL_N_FUZZY];  /* the packed Mamdani system (ARFIC kernel; one unused entry otherwise) */
    double s0[ARFIC_CTRL_N_STATE];     /* the state after init/reset */
} arfic_ctrl_params;

/* The controller's whole state; the caller owns it (stack, static or heap), one per controller. */
typedef struct arfic_ctrl_state {
    double s[ARFIC_CTRL_N_STATE];      /* state slots (arfic's CTRL_S, then the kind's) */
    const arfic_ctrl_params *par;      /* set by arfic_ctrl_init */
} arfic_ctrl_state;

/* The scenario's parameters (arfic_ctrl_params.c). */
const arfic_ctrl_params *arfic_ctrl_scenario(void);

/* Bind st to par (NULL: arfic_ctrl_scenario()) and reset it.  par must outlive st. */
void arfic_ctrl_init(arfic_ctrl_state *st, const arfic_ctrl_params *par);

/* Back to the initial state: fault cleared, estimates and integrators at their start values. */
void arfic_ctrl_reset(arfic_ctrl_state *st);

/* One control period: the valve voltage [V], within +-u_max (u_safe once faulted).
 * meas and ref are read, diag (may be NULL) is written; call once per period, in time order. */
double arfic_ctrl_step(arfic_ctrl_state *st, const double *meas, const double *ref, double *diag);

/* 1 once a fault has latched (cleared by arfic_ctrl_reset), else 0. */
int arfic_ctrl_fault(const arfic_ctrl_state *st);

/* Implausible samples replaced by their channel's last good value since the last reset. */
double arfic_ctrl_n_replaced(const arfic_ctrl_state *st);

#ifdef __cplusplus
}
#endif

#endif /* ARFIC_CTRL_H */
