/* The actuator of an arfic scenario (paper Eqs 1-6) in C99, translated from arfic.plant.dynamics ([D27]).
 *
 * State x = [x_p, v, P1, P2, P_L] (m, m/s, Pa, Pa, Pa); input u, the drive-valve voltage [V]; exogenous
 * inputs exo = [load input (u_L [V] of a load cylinder, the force [N] of a prescribed force, 0 for a
 * spring-damper), f_d, the lumped disturbance [N]], held over a control period like u.
 * No allocation, no globals, only <math.h>: the caller owns every struct.  Built with -ffp-contract=off
 * (no fused multiply-add) and the same libm, it computes the simulator's numbers bit for bit.
 */
#ifndef ARFIC_PLANT_H
#define ARFIC_PLANT_H

#include "arfic_plant_config.h"

#define ARFIC_PLANT_N_STATE 5
#define ARFIC_PLANT_N_EXO 2

/* The plant's numbers: the packed arrays of the simulator (slots in arfic_plant_config.h). */
typedef struct arfic_plant_params {
    double p[ARFIC_PLANT_NP];        /* PlantParams.pack(): ARFIC_PLANT_P_* slots */
    double load[ARFIC_PLANT_NLOAD];  /* the load's pack(): [kind, its numbers or its input schedule] */
    double dist[ARFIC_PLANT_NDIST];  /* the disturbance schedule f_d(t) [N], packed */
    double dt;                       /* control period [s] */
    double h;                        /* RK4 step [s] = dt / substeps */
    int substeps;                    /* RK4 steps per control period */
    double x0[ARFIC_PLANT_N_STATE];  /* initial state */
} arfic_plant_params;

/* Events of a period, as the simulator's: 0 none, 1 the piston reached a stroke end, 2 non-finite state. */
#define ARFIC_PLANT_OK 0
#define ARFIC_PLANT_STROKE_END 1
#define ARFIC_PLANT_DIVERGED 2

/* The scenario's numbers (arfic_plant_params.c, generated). */
void arfic_plant_scenario(arfic_plant_params *prm);

/* x = x0. */
void arfic_plant_init(const arfic_plant_params *prm, double x[ARFIC_PLANT_N_STATE]);

/* The scenario's exogenous inputs at time t [s]: its load schedule and disturbance schedule. */
void arfic_plant_exogenous(const arfic_plant_params *prm, double t, double exo[ARFIC_PLANT_N_EXO]);

/* Load force F_L on the mass [N] (positive opposes +x motion, Eq 1). */
double arfic_plant_load_force(const arfic_plant_params *prm, const double x[ARFIC_PLANT_N_STATE],
                              const double exo[ARFIC_PLANT_N_EXO]);

/* dx/dt at x with valve voltage u [V] and inputs exo. */
void arfic_plant_derivatives(const arfic_plant_params *prm, const double x[ARFIC_PLANT_N_STATE], double u,
                             const double exo[ARFIC_PLANT_N_EXO], double dx[ARFIC_PLANT_N_STATE]);

/* Advance x by n RK4 steps of h [s], u and exo held; returns an event (x then holds the state at the end of
 * the step that crossed it). */
int arfic_plant_rk4(const arfic_plant_params *prm, double x[ARFIC_PLANT_N_STATE], double u,
                    const double exo[ARFIC_PLANT_N_EXO], double h, int n);

/* One control period: arfic_plant_rk4 with the scenario's h and substeps. */
int arfic_plant_period(const arfic_plant_params *prm, double x[ARFIC_PLANT_N_STATE], double u,
                       const double exo[ARFIC_PLANT_N_EXO]);

#endif
