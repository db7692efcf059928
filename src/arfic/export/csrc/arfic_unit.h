/* What a unit gives the FMI wrappers (arfic_fmi3.c, arfic_fmi2.c): its variables by value reference, all
 * float64, value reference 0 the time; a unit advances by whole control periods. */
#ifndef ARFIC_UNIT_H
#define ARFIC_UNIT_H

#include <stddef.h>

typedef struct arfic_unit arfic_unit; /* defined by the unit */

/* Bytes of a unit (the wrapper allocates the instance, the unit itself allocates nothing). */
size_t arfic_unit_size(void);

/* Start values and the model's initial state, at start time t0 [s]. */
void arfic_unit_start(arfic_unit *unit, double t0);

/* 0 if value reference vr exists; its value in *value. */
int arfic_unit_get(arfic_unit *unit, unsigned vr, double *value);

/* 0 if vr is an input (or, while initializing, a tunable start value) and now holds value. */
int arfic_unit_set(arfic_unit *unit, unsigned vr, double value, int initializing);

/* Advance from t [s] by h [s], a whole number of control periods: 0 done, 1 the unit stopped (an event,
 * described in msg), -1 an invalid step (described in msg). */
int arfic_unit_step(arfic_unit *unit, double t, double h, char *msg, size_t len);

#endif
