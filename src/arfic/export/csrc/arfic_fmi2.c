/* FMI 2.0 co-simulation over an arfic unit (arfic_unit.h): instance life cycle, real access and fmi2DoStep;
 * every other function of the standard reports that it is not supported. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#include "arfic_unit.h"
#include "arfic_unit_config.h"

typedef enum { INSTANTIATED, INITIALIZATION, STEP, TERMINATED, FAILED } mode;

typedef struct {
    arfic_unit *unit;
    mode mode;
    int logging;
    double t0;
    fmi2CallbackFunctions cb;
    char name[64];
} instance;

static void say(instance *c, fmi2Status status, const char *category, const char *text)
{
    if (c->cb.logger && (c->logging || status != fmi2OK))
        c->cb.logger(c->cb.componentEnvironment, c->name, status, category, "%s", text);
}

static fmi2Status unsupported(fmi2Component inst, const char *function)
{
    char text[160];
    if (inst) {
        snprintf(text, sizeof text, "%s is not supported by this unit (co-simulation, reals only)", function);
        say((instance *)inst, fmi2Error, "logStatusError", text);
    }
    return fmi2Error;
}

static int in(instance *c, const char *function, int allowed)
{
    char text[160];
    if (!c)
        return 0;
    if (allowed & (1 << c->mode))
        return 1;
    snprintf(text, sizeof text, "%s called in a state that does not allow it", function);
    say(c, fmi2Error, "logStatusError", text);
    return 0;
}

#define ANY ((1 << INSTANTIATED) | (1 << INITIALIZATION) | (1 << STEP) | (1 << TERMINATED) | (1 << FAILED))

const char *fmi2GetTypesPlatform(void)
{
    return fmi2TypesPlatform;
}

const char *fmi2GetVersion(void)
{
    return fmi2Version;
}

fmi2Status fmi2SetDebugLogging(fmi2Component inst, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories;
    (void)categories;
    if (!in((instance *)inst, "fmi2SetDebugLogging", ANY))
        return fmi2Error;
    ((instance *)inst)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    instance *c;
    const char *name = instanceName ? instanceName : "";
    (void)fmuResourceLocation;
    (void)visible;
    if (fmuType != fmi2CoSimulation || !fmuGUID || strcmp(fmuGUID, ARFIC_UNIT_TOKEN) != 0) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Error, "logStatusError", "%s",
                              fmuType != fmi2CoSimulation ? "this unit is co-simulation only"
                                                          : "the GUID is not this unit's (" ARFIC_UNIT_TOKEN ")");
        return NULL;
    }
    c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->unit = calloc(1, arfic_unit_size());
    if (!c->unit) {
        free(c);
        return NULL;
    }
    if (functions)
        c->cb = *functions;
    c->logging = loggingOn;
    snprintf(c->name, sizeof c->name, "%s", name);
    arfic_unit_start(c->unit, 0.0);
    c->mode = INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component inst)
{
    instance *c = (instance *)inst;
    if (!c)
        return;
    free(c->unit);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component inst, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    instance *c = (instance *)inst;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!in(c, "fmi2SetupExperiment", 1 << INSTANTIATED))
        return fmi2Error;
    c->t0 = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component inst)
{
    instance *c = (instance *)inst;
    if (!in(c, "fmi2EnterInitializationMode", 1 << INSTANTIATED))
        return fmi2Error;
    arfic_unit_start(c->unit, c->t0);
    c->mode = INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component inst)
{
    instance *c = (instance *)inst;
    if (!in(c, "fmi2ExitInitializationMode", 1 << INITIALIZATION))
        return fmi2Error;
    c->mode = STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component inst)
{
    instance *c = (instance *)inst;
    if (!in(c, "fmi2Terminate", (1 << STEP) | (1 << TERMINATED) | (1 << FAILED)))
        return fmi2Error;
    c->mode = TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component inst)
{
    instance *c = (instance *)inst;
    if (!in(c, "fmi2Reset", ANY))
        return fmi2Error;
    memset(c->unit, 0, arfic_unit_size());
    arfic_unit_start(c->unit, 0.0);
    c->t0 = 0.0;
    c->mode = INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component inst, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    instance *c = (instance *)inst;
    char text[96];
    size_t i;
    if (!in(c, "fmi2GetReal", (1 << INITIALIZATION) | (1 << STEP) | (1 << TERMINATED) | (1 << FAILED)))
        return fmi2Error;
    for (i = 0; i < nvr; i++)
        if (vr[i] == 0 || arfic_unit_get(c->unit, vr[i], &value[i]) != 0) {
            snprintf(text, sizeof text, "fmi2GetReal: no real variable has value reference %u", (unsigned)vr[i]);
            say(c, fmi2Error, "logStatusError", text);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component inst, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    instance *c = (instance *)inst;
    char text[96];
    size_t i;
    if (!in(c, "fmi2SetReal", (1 << INSTANTIATED) | (1 << INITIALIZATION) | (1 << STEP)))
        return fmi2Error;
    for (i = 0; i < nvr; i++)
        if (arfic_unit_set(c->unit, vr[i], value[i], c->mode != STEP) != 0) {
            snprintf(text, sizeof text, "fmi2SetReal: value reference %u is not an input", (unsigned)vr[i]);
            say(c, fmi2Error, "logStatusError", text);
            return fmi2Error;
        }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component inst, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    instance *c = (instance *)inst;
    char msg[256];
    int r;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!in(c, "fmi2DoStep", 1 << STEP))
        return fmi2Error;
    r = arfic_unit_step(c->unit, currentCommunicationPoint, communicationStepSize, msg, sizeof msg);
    if (r < 0) {
        say(c, fmi2Error, "logStatusError", msg);
        return fmi2Error;
    }
    if (r > 0) {
        say(c, fmi2Warning, "logStatusWarning", msg);
        c->mode = FAILED;
        return fmi2Discard;
    }
    return fmi2OK;
}

/* Not supported: */

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    (void)vr; (void)nvr; (void)value;
    return unsupported(c, "fmi2GetInteger");
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    (void)vr; (void)nvr; (void)value;
    return unsupported(c, "fmi2GetBoolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    (void)vr; (void)nvr; (void)value;
    return unsupported(c, "fmi2GetString");
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    (void)vr; (void)nvr; (void)value;
    return unsupported(c, "fmi2SetInteger");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    (void)vr; (void)nvr; (void)value;
    return unsupported(c, "fmi2SetBoolean");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    (void)vr; (void)nvr; (void)value;
    return unsupported(c, "fmi2SetString");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate* FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate* FMUstate)
{
    (void)FMUstate;
    return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t* size)
{
    (void)FMUstate; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    (void)FMUstate; (void)serializedState; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate*
    FMUstate)
{
    (void)serializedState; (void)size; (void)FMUstate;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
    const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    return unsupported(c, "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo* fmi2eventInfo)
{
    (void)fmi2eventInfo;
    return unsupported(c, "fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    return unsupported(c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint, fmi2Boolean*
    enterEventMode, fmi2Boolean* terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return unsupported(c, "fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    return unsupported(c, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(c, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives; (void)nx;
    return unsupported(c, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators; (void)ni;
    return unsupported(c, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x; (void)nx;
    return unsupported(c, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal; (void)nx;
    return unsupported(c, "fmi2GetNominalsOfContinuousStates");
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer
    order[], const fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const
    fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    return unsupported(c, "fmi2CancelStep");
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status* value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real* value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer* value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean* value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String* value)
{
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

