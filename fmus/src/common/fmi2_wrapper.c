/* FMI 2.0 interface (ModelExchange and CoSimulation) over the fmuloop core (fmu_core.h). */
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "fmu_core.h"

#define COMP ((ModelInstance *)c)
#define CHECK_COMP(fname) \
    if (!c) return fmi2Error; \
    if (COMP->mode == MODE_ERROR) { \
        core_log(COMP, ST_ERROR, "logStatusError", fname ": the instance is in error state"); \
        return fmi2Error; }

/* The instance: the core's flat struct first (FMU state = a copy of it), then the callbacks. */
typedef struct { ModelInstance m; fmi2CallbackFunctions cb; } Instance2;

static void fmi2_log(ModelInstance *comp, Status status, const char *category, const char *msg) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)comp->fmi_callbacks;
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, comp->instance_name, (fmi2Status)status, category, msg);
}

static fmi2Status fail(fmi2Component c, Status s) {
    if (s >= ST_ERROR) COMP->mode = MODE_ERROR;
    return (fmi2Status)s;
}

static fmi2Status unsupported(fmi2Component c, const char *fname) {
    if (c) core_log(COMP, ST_ERROR, "logStatusError", "%s is not supported by this FMU", fname);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n,
                               const fmi2String categories[]) {
    (void)n; (void)categories;
    if (!c) return fmi2Error;
    COMP->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    (void)fmuResourceLocation; (void)visible;
    if (!functions || !functions->logger) return NULL;
    Instance2 *inst = (Instance2 *)calloc(1, sizeof(Instance2));
    if (!inst) return NULL;
    ModelInstance *comp = &inst->m;
    inst->cb = *functions;                 /* keep our own copy of the callbacks */
    strncpy(comp->instance_name, instanceName ? instanceName : "", sizeof(comp->instance_name) - 1);
    comp->fmi_callbacks = &inst->cb;
    comp->log = fmi2_log;
    comp->logging_on = loggingOn;
    comp->is_cs = fmuType == fmi2CoSimulation;
    if (fmuGUID && strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0) {
        core_log(comp, ST_ERROR, "logStatusError", "wrong GUID %s, expected %s", fmuGUID,
                 INSTANTIATION_TOKEN);
        free(comp);
        return NULL;
    }
    core_reset(comp);
    return comp;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK_COMP("fmi2SetupExperiment")
    COMP->start_time = startTime;
    COMP->r[vr_time] = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK_COMP("fmi2EnterInitializationMode")
    COMP->mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK_COMP("fmi2ExitInitializationMode")
    model_initialize(COMP);
    COMP->mode = COMP->is_cs ? MODE_STEP : MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    if (!c) return fmi2Error;
    COMP->mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!c) return fmi2Error;
    core_reset(COMP);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    CHECK_COMP("fmi2GetReal")
    for (size_t i = 0; i < nvr; ++i) {
        Status s = core_get_real(COMP, vr[i], &value[i]);
        if (s != ST_OK) return fail(c, s);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    CHECK_COMP("fmi2SetReal")
    for (size_t i = 0; i < nvr; ++i) {
        Status s = core_set_real(COMP, vr[i], value[i]);
        if (s != ST_OK) return (fmi2Status)s;
    }
    return fmi2OK;
}

#define NO_VARS(fn, T) \
fmi2Status fn(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, T value[]) { \
    (void)vr; (void)value; \
    if (nvr == 0) return fmi2OK; \
    return unsupported(c, #fn " (the FMU has only Real variables)"); }
NO_VARS(fmi2GetInteger, fmi2Integer)
NO_VARS(fmi2GetBoolean, fmi2Boolean)
NO_VARS(fmi2GetString, fmi2String)
NO_VARS(fmi2SetInteger, const fmi2Integer)
NO_VARS(fmi2SetBoolean, const fmi2Boolean)
NO_VARS(fmi2SetString, const fmi2String)

/* FMU state: a heap copy of the instance (the instance is one flat struct). */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    if (!c || !state) return fmi2Error;
    if (!*state) *state = malloc(sizeof(ModelInstance));
    if (!*state) return fmi2Error;
    memcpy(*state, c, sizeof(ModelInstance));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    if (!c || !state) return fmi2Error;
    memcpy(c, state, sizeof(ModelInstance));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    if (state) { free(*state); *state = NULL; }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    (void)s; (void)size; return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n,
                                   fmi2FMUstate *s) {
    (void)s; (void)b; (void)n; return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference k[], size_t nk,
                                        const fmi2Real dk[], fmi2Real du[]) {
    (void)u; (void)nu; (void)k; (void)nk; (void)dk; (void)du;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ---------------- Model Exchange ---------------- */
fmi2Status fmi2EnterEventMode(fmi2Component c) {
    CHECK_COMP("fmi2EnterEventMode")
    COMP->mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    CHECK_COMP("fmi2NewDiscreteStates")
    COMP->values_changed = 0;
    model_event_update(COMP);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = COMP->values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    CHECK_COMP("fmi2EnterContinuousTimeMode")
    COMP->mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetPrior,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminate) {
    (void)noSetPrior;
    CHECK_COMP("fmi2CompletedIntegratorStep")
    *enterEventMode = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    CHECK_COMP("fmi2SetTime")
    COMP->r[vr_time] = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    CHECK_COMP("fmi2SetContinuousStates")
    if (nx != NX) return unsupported(c, "fmi2SetContinuousStates with a wrong nx");
    core_set_states(COMP, x);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    CHECK_COMP("fmi2GetDerivatives")
    if (nx != NX) return unsupported(c, "fmi2GetDerivatives with a wrong nx");
    return fail(c, core_get_derivatives(COMP, dx));
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t nz) {
    CHECK_COMP("fmi2GetEventIndicators")
    if (nz != NZ) return unsupported(c, "fmi2GetEventIndicators with a wrong nz");
    if (NZ > 0) core_get_event_indicators(COMP, z);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    CHECK_COMP("fmi2GetContinuousStates")
    if (nx != NX) return unsupported(c, "fmi2GetContinuousStates with a wrong nx");
    core_get_states(COMP, x);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    if (!c) return fmi2Error;
    for (size_t i = 0; i < nx; ++i) x_nominal[i] = 1.0;
    return fmi2OK;
}

/* ---------------- Co-Simulation ---------------- */
/* canInterpolateInputs: first derivatives (maxInputDerivativeOrder 1), used by the next
 * fmi2DoStep at every RK4 stage, then reset to zero. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    CHECK_COMP("fmi2SetRealInputDerivatives")
    for (size_t i = 0; i < nvr; ++i) {
        if (order[i] != 1) {
            core_log(COMP, ST_ERROR, "logStatusError", "fmi2SetRealInputDerivatives: order %d "
                     "of value reference %u; this FMU takes first derivatives only",
                     (int)order[i], (unsigned)vr[i]);
            return fmi2Error;
        }
        if (core_set_input_derivative(COMP, vr[i], value[i]) != ST_OK) return fmi2Error;
    }
    return fmi2OK;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    CHECK_COMP("fmi2DoStep")
    return fail(c, core_do_step(COMP, t, h));
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) { *value = COMP->r[vr_time]; return fmi2OK; }
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    if (!c) return fmi2Error;
    if (s == fmi2Terminated) { *value = fmi2False; return fmi2OK; }
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value; return unsupported(c, "fmi2GetStringStatus");
}
