/* FMI 3.0 interface (ModelExchange and CoSimulation) over the fmuloop core (fmu_core.h). */
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "fmu_core.h"

/* The instance: the core's flat struct first (FMU state = a copy of it), then the callbacks. */
typedef struct {
    ModelInstance m;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log_message;
    fmi3IntermediateUpdateCallback intermediate_update;
} Instance3;

#define COMP ((ModelInstance *)instance)
#define CHECK_COMP(fname) \
    if (!instance) return fmi3Error; \
    if (COMP->mode == MODE_ERROR) { \
        core_log(COMP, ST_ERROR, "logStatusError", fname ": the instance is in the error state"); \
        return fmi3Error; }

static void fmi3_log(ModelInstance *comp, Status status, const char *category, const char *msg) {
    Instance3 *inst = (Instance3 *)comp;
    if (inst->log_message) inst->log_message(inst->env, (fmi3Status)status, category, msg);
}

static fmi3Status fail(fmi3Instance instance, Status s) {
    if (s >= ST_ERROR) COMP->mode = MODE_ERROR;
    return (fmi3Status)s;
}

static fmi3Status unsupported(fmi3Instance instance, const char *fname) {
    if (instance)
        core_log(COMP, ST_ERROR, "logStatusError", "%s is not supported by this FMU", fname);
    return fmi3Error;
}

/* providesIntermediateUpdate: at every RK4 stage time of a doStep the importer may set the
 * inputs (each declared intermediateUpdate="true"), e.g. to its interpolation polynomial. */
static void fmi3_intermediate(ModelInstance *comp, double t) {
    Instance3 *inst = (Instance3 *)comp;
    fmi3Boolean early = fmi3False;
    fmi3Float64 early_time = t;
    inst->intermediate_update(inst->env, t, fmi3True, fmi3False, fmi3False, fmi3False, &early,
                              &early_time);
}

static ModelInstance *instantiate(fmi3String name, fmi3String token, fmi3Boolean loggingOn,
                                  int is_cs, fmi3InstanceEnvironment env,
                                  fmi3LogMessageCallback logMessage) {
    Instance3 *inst = (Instance3 *)calloc(1, sizeof(Instance3));
    if (!inst) return NULL;
    ModelInstance *comp = &inst->m;
    inst->env = env;
    inst->log_message = logMessage;
    strncpy(comp->instance_name, name ? name : "", sizeof(comp->instance_name) - 1);
    comp->log = fmi3_log;
    comp->logging_on = loggingOn;
    comp->is_cs = is_cs;
    if (token && strcmp(token, INSTANTIATION_TOKEN) != 0) {
        core_log(comp, ST_ERROR, "logStatusError", "wrong instantiationToken %s, expected %s",
                 token, INSTANTIATION_TOKEN);
        free(inst);
        return NULL;
    }
    core_reset(comp);
    return comp;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t n,
                               const fmi3String categories[]) {
    (void)n; (void)categories;
    if (!instance) return fmi3Error;
    COMP->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)resourcePath; (void)visible;
    return instantiate(instanceName, instantiationToken, loggingOn, 0, instanceEnvironment,
                       logMessage);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)resourcePath; (void)visible; (void)earlyReturnAllowed;
    if (eventModeUsed && logMessage)   /* hasEventMode="false": events are handled in doStep */
        logMessage(instanceEnvironment, fmi3Warning, "logStatusWarning",
                   "eventModeUsed is ignored: this FMU handles its events inside fmi3DoStep");
    for (size_t i = 0; i < nRequiredIntermediateVariables; ++i) {
        fmi3ValueReference vr = requiredIntermediateVariables[i];
        if (vr >= NR || VAR_KIND[vr] != KIND_INPUT) {
            if (logMessage)
                logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                           "requiredIntermediateVariables: only the inputs are intermediate "
                           "variables of this FMU");
            return NULL;
        }
    }
    ModelInstance *comp = instantiate(instanceName, instantiationToken, loggingOn, 1,
                                      instanceEnvironment, logMessage);
    if (comp && intermediateUpdate && nRequiredIntermediateVariables > 0) {
        ((Instance3 *)comp)->intermediate_update = intermediateUpdate;
        comp->intermediate = fmi3_intermediate;
    }
    return comp;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String token,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)token; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(env, fmi3Error, "logStatusError", "ScheduledExecution is not supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK_COMP("fmi3EnterInitializationMode")
    COMP->start_time = startTime;
    COMP->r[vr_time] = startTime;
    COMP->mode = MODE_INITIALIZATION;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK_COMP("fmi3ExitInitializationMode")
    model_initialize(COMP);
    COMP->mode = COMP->is_cs ? MODE_STEP : MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    CHECK_COMP("fmi3EnterEventMode")
    COMP->mode = MODE_EVENT;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    COMP->mode = MODE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    if (!instance) return fmi3Error;
    core_reset(COMP);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    CHECK_COMP("fmi3GetFloat64")
    if (nValues < nvr) return unsupported(instance, "fmi3GetFloat64 with nValues < nvr");
    for (size_t i = 0; i < nvr; ++i) {
        Status s = core_get_real(COMP, vr[i], &values[i]);
        if (s != ST_OK) return fail(instance, s);
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    CHECK_COMP("fmi3SetFloat64")
    if (nValues < nvr) return unsupported(instance, "fmi3SetFloat64 with nValues < nvr");
    for (size_t i = 0; i < nvr; ++i) {
        Status s = core_set_real(COMP, vr[i], values[i]);
        if (s != ST_OK) return (fmi3Status)s;
    }
    return fmi3OK;
}

/* The bundled FMUs have Float64 variables only. */
#define NO_GET(fn, T) \
fmi3Status fn(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, T values[], \
              size_t nValues) { \
    (void)vr; (void)values; (void)nValues; \
    if (nvr == 0) return fmi3OK; \
    return unsupported(instance, #fn " (the FMU has only Float64 variables)"); }
#define NO_SET(fn, T) NO_GET(fn, const T)
NO_GET(fmi3GetFloat32, fmi3Float32)   NO_SET(fmi3SetFloat32, fmi3Float32)
NO_GET(fmi3GetInt8, fmi3Int8)         NO_SET(fmi3SetInt8, fmi3Int8)
NO_GET(fmi3GetUInt8, fmi3UInt8)       NO_SET(fmi3SetUInt8, fmi3UInt8)
NO_GET(fmi3GetInt16, fmi3Int16)       NO_SET(fmi3SetInt16, fmi3Int16)
NO_GET(fmi3GetUInt16, fmi3UInt16)     NO_SET(fmi3SetUInt16, fmi3UInt16)
NO_GET(fmi3GetInt32, fmi3Int32)       NO_SET(fmi3SetInt32, fmi3Int32)
NO_GET(fmi3GetUInt32, fmi3UInt32)     NO_SET(fmi3SetUInt32, fmi3UInt32)
NO_GET(fmi3GetInt64, fmi3Int64)       NO_SET(fmi3SetInt64, fmi3Int64)
NO_GET(fmi3GetUInt64, fmi3UInt64)     NO_SET(fmi3SetUInt64, fmi3UInt64)
NO_GET(fmi3GetBoolean, fmi3Boolean)   NO_SET(fmi3SetBoolean, fmi3Boolean)
NO_GET(fmi3GetString, fmi3String)     NO_SET(fmi3SetString, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : unsupported(instance, "fmi3GetBinary");
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr; (void)valueSizes; (void)values; (void)nValues;
    return nvr == 0 ? fmi3OK : unsupported(instance, "fmi3SetBinary");
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    (void)vr; (void)values; return nvr == 0 ? fmi3OK : unsupported(instance, "fmi3GetClock");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    (void)vr; (void)values; return nvr == 0 ? fmi3OK : unsupported(instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *n) {
    (void)vr; (void)n; return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t a[], fmi3ValueReference b[], size_t c[],
                                       fmi3DependencyKind d[], size_t n) {
    (void)dependent; (void)a; (void)b; (void)c; (void)d; (void)n;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

/* FMU state: a heap copy of the core struct. */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state) {
    if (!instance || !state) return fmi3Error;
    if (!*state) *state = malloc(sizeof(ModelInstance));
    if (!*state) return fmi3Error;
    memcpy(*state, instance, sizeof(ModelInstance));
    return fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state) {
    if (!instance || !state) return fmi3Error;
    memcpy(instance, state, sizeof(ModelInstance));
    return fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state) {
    (void)instance;
    if (state) { free(*state); *state = NULL; }
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *size) {
    (void)s; (void)size; return unsupported(instance, "fmi3SerializedFMUStateSize");
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s, fmi3Byte b[], size_t n) {
    (void)s; (void)b; (void)n; return unsupported(instance, "fmi3SerializeFMUState");
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte b[], size_t n,
                                   fmi3FMUState *s) {
    (void)s; (void)b; (void)n; return unsupported(instance, "fmi3DeserializeFMUState");
}

#define NO_DERIVATIVE(fn) \
fmi3Status fn(fmi3Instance instance, const fmi3ValueReference u[], size_t nu, \
              const fmi3ValueReference k[], size_t nk, const fmi3Float64 seed[], size_t ns, \
              fmi3Float64 sens[], size_t nsens) { \
    (void)u; (void)nu; (void)k; (void)nk; (void)seed; (void)ns; (void)sens; (void)nsens; \
    return unsupported(instance, #fn); }
NO_DERIVATIVE(fmi3GetDirectionalDerivative)
NO_DERIVATIVE(fmi3GetAdjointDerivative)

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode");
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  fmi3Float64 iv[], fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)iv; (void)q; return unsupported(instance, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   fmi3UInt64 c[], fmi3UInt64 r[], fmi3IntervalQualifier q[]) {
    (void)vr; (void)n; (void)c; (void)r; (void)q;
    return unsupported(instance, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               fmi3Float64 s[]) {
    (void)vr; (void)n; (void)s; return unsupported(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                fmi3UInt64 c[], fmi3UInt64 r[]) {
    (void)vr; (void)n; (void)c; (void)r; return unsupported(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                  const fmi3Float64 iv[]) {
    (void)vr; (void)n; (void)iv; return unsupported(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                   const fmi3UInt64 c[], const fmi3UInt64 r[]) {
    (void)vr; (void)n; (void)c; (void)r;
    return unsupported(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                               const fmi3Float64 s[]) {
    (void)vr; (void)n; (void)s; return unsupported(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t n,
                                const fmi3UInt64 c[], const fmi3UInt64 r[]) {
    (void)vr; (void)n; (void)c; (void)r; return unsupported(instance, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    CHECK_COMP("fmi3EvaluateDiscreteStates")
    return fmi3OK;
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    CHECK_COMP("fmi3UpdateDiscreteStates")
    COMP->values_changed = 0;
    model_event_update(COMP);
    *discreteStatesNeedUpdate = fmi3False;
    *terminateSimulation = fmi3False;
    *nominalsOfContinuousStatesChanged = fmi3False;
    *valuesOfContinuousStatesChanged = COMP->values_changed ? fmi3True : fmi3False;
    *nextEventTimeDefined = fmi3False;
    *nextEventTime = 0.0;
    return fmi3OK;
}

/* ---------------- Model Exchange ---------------- */
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    CHECK_COMP("fmi3EnterContinuousTimeMode")
    COMP->mode = MODE_CONTINUOUS;
    return fmi3OK;
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetPrior,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    (void)noSetPrior;
    CHECK_COMP("fmi3CompletedIntegratorStep")
    *enterEventMode = fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    CHECK_COMP("fmi3SetTime")
    COMP->r[vr_time] = time;
    return fmi3OK;
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    CHECK_COMP("fmi3SetContinuousStates")
    if (nx != NX) return unsupported(instance, "fmi3SetContinuousStates with a wrong nx");
    core_set_states(COMP, x);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    CHECK_COMP("fmi3GetContinuousStateDerivatives")
    if (nx != NX) return unsupported(instance, "fmi3GetContinuousStateDerivatives: wrong nx");
    return fail(instance, core_get_derivatives(COMP, dx));
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    CHECK_COMP("fmi3GetEventIndicators")
    if (nz != NZ) return unsupported(instance, "fmi3GetEventIndicators with a wrong nz");
    if (NZ > 0) core_get_event_indicators(COMP, z);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    CHECK_COMP("fmi3GetContinuousStates")
    if (nx != NX) return unsupported(instance, "fmi3GetContinuousStates with a wrong nx");
    core_get_states(COMP, x);
    return fmi3OK;
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nx) {
    if (!instance) return fmi3Error;
    for (size_t i = 0; i < nx; ++i) nominals[i] = 1.0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    if (!instance) return fmi3Error;
    *n = NZ;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    if (!instance) return fmi3Error;
    *n = NX;
    return fmi3OK;
}

/* ---------------- Co-Simulation ---------------- */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    CHECK_COMP("fmi3EnterStepMode")
    COMP->mode = MODE_STEP;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)vr; (void)nvr; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetPrior, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    (void)noSetPrior;
    CHECK_COMP("fmi3DoStep")
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    Status s = core_do_step(COMP, t, h);
    *lastSuccessfulTime = s == ST_OK ? t + h : t;
    return fail(instance, s);
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}
