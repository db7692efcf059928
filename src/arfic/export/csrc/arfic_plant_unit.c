/* The plant as an FMI unit (arfic_unit.h): inputs u, the load input and f_d held over each control period,
 * outputs the state and the load force F_L at the current time (ideal sensors: the true values). */
#include <math.h>
#include <stdio.h>

#include "arfic_plant.h"
#include "arfic_unit.h"
#include "arfic_unit_config.h"

struct arfic_unit {
    arfic_plant_params prm;
    double x[ARFIC_PLANT_N_STATE];
    double u, exo[ARFIC_PLANT_N_EXO]; /* valve voltage [V]; load input, disturbance f_d [N] */
    double t0;                        /* start time [s] */
    long long k;                      /* control periods done */
    int event;
};

size_t arfic_unit_size(void)
{
    return sizeof(struct arfic_unit);
}

void arfic_unit_start(arfic_unit *unit, double t0)
{
    arfic_plant_scenario(&unit->prm);
    arfic_plant_init(&unit->prm, unit->x);
    unit->u = ARFIC_START_U;
    unit->exo[0] = ARFIC_START_LOAD_IN;
    unit->exo[1] = ARFIC_START_F_D;
    unit->t0 = t0;
    unit->k = 0;
    unit->event = ARFIC_PLANT_OK;
}

int arfic_unit_get(arfic_unit *unit, unsigned vr, double *value)
{
    if (vr == 0)
        *value = unit->t0 + (double)unit->k * unit->prm.dt;
    else if (vr == ARFIC_VR_U)
        *value = unit->u;
#ifdef ARFIC_VR_LOAD_IN
    else if (vr == ARFIC_VR_LOAD_IN)
        *value = unit->exo[0];
#endif
    else if (vr == ARFIC_VR_F_D)
        *value = unit->exo[1];
    else if (vr >= ARFIC_VR_STATE && vr < ARFIC_VR_STATE + ARFIC_PLANT_N_STATE)
        *value = unit->x[vr - ARFIC_VR_STATE];
    else if (vr == ARFIC_VR_F_L)
        *value = arfic_plant_load_force(&unit->prm, unit->x, unit->exo);
    else if (vr >= ARFIC_VR_PARAM && vr < ARFIC_VR_PARAM + ARFIC_N_PARAM)
        *value = unit->prm.p[vr - ARFIC_VR_PARAM];
    else
        return -1;
    return 0;
}

int arfic_unit_set(arfic_unit *unit, unsigned vr, double value, int initializing)
{
    (void)initializing;
    if (vr == ARFIC_VR_U)
        unit->u = value;
#ifdef ARFIC_VR_LOAD_IN
    else if (vr == ARFIC_VR_LOAD_IN)
        unit->exo[0] = value;
#endif
    else if (vr == ARFIC_VR_F_D)
        unit->exo[1] = value;
    else
        return -1;
    return 0;
}

int arfic_unit_step(arfic_unit *unit, double t, double h, char *msg, size_t len)
{
    double dt = unit->prm.dt, n = floor(h / dt + 0.5), now = unit->t0 + (double)unit->k * dt;
    long long i;
    if (!(fabs(t - now) <= 1e-9 * (fabs(now) + dt))) {
        snprintf(msg, len, "currentCommunicationPoint = %.17g s, but the unit is at %.17g s", t, now);
        return -1;
    }
    if (!(n >= 1.0 && fabs(h - n * dt) <= 1e-9 * h)) {
        snprintf(msg, len, "communicationStepSize = %.17g s: must be a whole number of control periods of %.17g s",
                 h, dt);
        return -1;
    }
    for (i = 0; i < (long long)n && unit->event == ARFIC_PLANT_OK; i++) {
        unit->event = arfic_plant_period(&unit->prm, unit->x, unit->u, unit->exo);
        unit->k++;
    }
    if (unit->event == ARFIC_PLANT_STROKE_END) {
        snprintf(msg, len, "the piston reached a stroke end (x_p = %.6g m) in the period ending at t = %.6g s",
                 unit->x[0], unit->t0 + (double)unit->k * dt);
        return 1;
    }
    if (unit->event == ARFIC_PLANT_DIVERGED) {
        snprintf(msg, len, "the plant state became non-finite in the period ending at t = %.6g s",
                 unit->t0 + (double)unit->k * dt);
        return 1;
    }
    return 0;
}
