/* The controller as an FMI unit (arfic_unit.h): inputs the measurements and the reference, outputs the valve
 * voltage u and the diagnostics.  The outputs at a communication point are the step computed from the inputs
 * at that point (a direct feedthrough, computed when first read); fmi3DoStep commits that step and runs the
 * controller once per control period, the inputs held. */
#include <stdio.h>
#include <math.h>

#include "arfic_ctrl.h"
#include "arfic_unit.h"
#include "arfic_unit_config.h"

struct arfic_unit {
    arfic_ctrl_state st;   /* committed: the state at the current point */
    arfic_ctrl_state next; /* the state after the step at the current point */
    double meas[ARFIC_CTRL_N_MEAS], ref[ARFIC_CTRL_N_REF], diag[ARFIC_CTRL_N_DIAG], u;
    int fresh;             /* next, u and diag are those of the current inputs */
    double t0;             /* start time [s] */
    long long k;           /* control periods done */
};

size_t arfic_unit_size(void)
{
    return sizeof(struct arfic_unit);
}

static double now(const arfic_unit *unit)
{
    return unit->t0 + (double)unit->k * ARFIC_CTRL_DT;
}

static void compute(arfic_unit *unit)
{
    if (unit->fresh)
        return;
    unit->meas[ARFIC_CTRL_MEAS_T] = now(unit);
    unit->next = unit->st;
    unit->u = arfic_ctrl_step(&unit->next, unit->meas, unit->ref, unit->diag);
    unit->fresh = 1;
}

void arfic_unit_start(arfic_unit *unit, double t0)
{
    const double meas0[ARFIC_CTRL_N_MEAS] = ARFIC_START_MEAS, ref0[ARFIC_CTRL_N_REF] = ARFIC_START_REF;
    int i;
    arfic_ctrl_init(&unit->st, NULL);
    for (i = 0; i < ARFIC_CTRL_N_MEAS; i++)
        unit->meas[i] = meas0[i];
    for (i = 0; i < ARFIC_CTRL_N_REF; i++)
        unit->ref[i] = ref0[i];
    unit->t0 = t0;
    unit->k = 0;
    unit->fresh = 0;
}

int arfic_unit_get(arfic_unit *unit, unsigned vr, double *value)
{
    if (vr == 0)
        *value = now(unit);
    else if (vr >= ARFIC_VR_MEAS && vr < ARFIC_VR_MEAS + ARFIC_CTRL_N_MEAS - 1)
        *value = unit->meas[ARFIC_CTRL_MEAS_X_P + (vr - ARFIC_VR_MEAS)];
    else if (vr >= ARFIC_VR_REF && vr < ARFIC_VR_REF + ARFIC_CTRL_N_REF)
        *value = unit->ref[vr - ARFIC_VR_REF];
    else if (vr == ARFIC_VR_U) {
        compute(unit);
        *value = unit->u;
    } else if (vr >= ARFIC_VR_DIAG && vr < ARFIC_VR_DIAG + ARFIC_CTRL_N_DIAG) {
        compute(unit);
        *value = unit->diag[vr - ARFIC_VR_DIAG];
    } else
        return -1;
    return 0;
}

int arfic_unit_set(arfic_unit *unit, unsigned vr, double value, int initializing)
{
    (void)initializing;
    if (vr >= ARFIC_VR_MEAS && vr < ARFIC_VR_MEAS + ARFIC_CTRL_N_MEAS - 1)
        unit->meas[ARFIC_CTRL_MEAS_X_P + (vr - ARFIC_VR_MEAS)] = value;
    else if (vr >= ARFIC_VR_REF && vr < ARFIC_VR_REF + ARFIC_CTRL_N_REF)
        unit->ref[vr - ARFIC_VR_REF] = value;
    else
        return -1;
    unit->fresh = 0;
    return 0;
}

int arfic_unit_step(arfic_unit *unit, double t, double h, char *msg, size_t len)
{
    double n = floor(h / ARFIC_CTRL_DT + 0.5);
    long long i;
    if (!(fabs(t - now(unit)) <= 1e-9 * (fabs(now(unit)) + ARFIC_CTRL_DT))) {
        snprintf(msg, len, "currentCommunicationPoint = %.17g s, but the unit is at %.17g s", t, now(unit));
        return -1;
    }
    if (!(n >= 1.0 && fabs(h - n * ARFIC_CTRL_DT) <= 1e-9 * h)) {
        snprintf(msg, len, "communicationStepSize = %.17g s: must be a whole number of control periods of %.17g s",
                 h, ARFIC_CTRL_DT);
        return -1;
    }
    for (i = 0; i < (long long)n; i++) {
        compute(unit);
        unit->st = unit->next;
        unit->k++;
        unit->fresh = 0;
    }
    return 0;
}
