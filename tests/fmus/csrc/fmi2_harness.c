#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L           /* strdup; also when built from sources/ */
#endif
/* FMI 2.0 wrapper of the test-FMU harness (ModelExchange and CoSimulation). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "harness.h"

#define M ((Inst *)c)
#define GUARD if (!c) return fmi2Error;

static void log_fmi2(Inst *m, int status, const char *msg) {
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)m->cb;
    if (cb && cb->logger) cb->logger(cb->componentEnvironment, m->name, (fmi2Status)status,
                                     "logAll", msg);
}

static void uri_to_path(const char *uri, char *out, size_t n) {
    const char *p = uri ? uri : "";
    size_t k = 0;
    if (strncmp(p, "file://", 7) == 0) p += 7;
    else if (strncmp(p, "file:", 5) == 0) p += 5;
    while (*p && k + 1 < n) {
        if (p[0] == '%' && p[1] && p[2]) {
            char hex[3] = {p[1], p[2], 0};
            out[k++] = (char)strtol(hex, NULL, 16);
            p += 3;
        } else out[k++] = *p++;
    }
    out[k] = 0;
    if (k && out[k - 1] != '/' && k + 1 < n) { out[k++] = '/'; out[k] = 0; }
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }
fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]) {
    (void)on; (void)n; (void)cat; GUARD return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String res,
                              const fmi2CallbackFunctions *cb, fmi2Boolean vis, fmi2Boolean lo) {
    (void)vis; (void)lo;
    Inst *m = (Inst *)calloc(1, sizeof(Inst));
    if (!m) return NULL;
    strncpy(m->name, name ? name : "", sizeof m->name - 1);
    m->cb = cb;
    m->log = log_fmi2;
    m->is_cs = type == fmi2CoSimulation;
    if (guid && strcmp(guid, GUID) != 0) { h_log(m, 3, "wrong GUID %s", guid); free(m); return NULL; }
    uri_to_path(res, m->resources, sizeof m->resources);
    strncpy(m->resource_uri, res ? res : "", sizeof m->resource_uri - 1);
    h_reset(m);
    if (!model_setup(m)) { free(m); return NULL; }
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    for (int s = 0; s < NSLOT; ++s) free(M->buf[s]);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,
                               fmi2Boolean sd, fmi2Real stop) {
    GUARD
#ifdef RESET_IN_SETUP
    set_starts(M);           /* 20-sim: the model's parameter values again */
#endif
    h_experiment(M, td != fmi2False, tol, t0, sd != fmi2False, stop);
    return fmi2OK;
}
fmi2Status fmi2EnterInitializationMode(fmi2Component c) { GUARD return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    GUARD
    model_init(M);
    M->initialized = 1;
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { GUARD return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { GUARD h_reset(M); return fmi2OK; }

static int check(Inst *m, fmi2ValueReference vr, int type, int set) {
    if (vr >= NVR || (VR_TYPE[vr] != type && !(type == T_INT && (VR_TYPE[vr] == T_ENUM ||
                                                    VR_TYPE[vr] == T_I32)))) {
        h_log(m, 3, "value reference %u has another type", vr);
        return 0;
    }
    if (set && !(VR_KIND[vr] == K_INPUT || VR_KIND[vr] == K_TUNABLE ||
                 (VR_KIND[vr] == K_FIXED && !m->initialized))) {
        h_log(m, 3, "value reference %u cannot be set now", vr);
        return 0;
    }
    return 1;
}

#define GET2(NAME, CT, TYPE, EXPR) \
fmi2Status fmi2Get##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, CT value[]) { \
    GUARD model_outputs(M); \
    for (size_t k = 0; k < n; ++k) { \
        if (!check(M, vr[k], TYPE, 0)) return fmi2Error; \
        Val *s = &M->v[VR_SLOT[vr[k]]]; (void)s; value[k] = (CT)(EXPR); } \
    return fmi2OK; }
#define SET2(NAME, CT, TYPE, STMT) \
fmi2Status fmi2Set##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n, const CT value[]) { \
    GUARD \
    for (size_t k = 0; k < n; ++k) { \
        if (!check(M, vr[k], TYPE, 1)) return fmi2Error; \
        Val *s = &M->v[VR_SLOT[vr[k]]]; STMT; } \
    return fmi2OK; }
GET2(Real, fmi2Real, T_REAL, s->d)
GET2(Integer, fmi2Integer, T_INT, s->i)
GET2(Boolean, fmi2Boolean, T_BOOL, s->i ? fmi2True : fmi2False)
SET2(Real, fmi2Real, T_REAL, s->d = value[k])
SET2(Integer, fmi2Integer, T_INT, s->i = value[k])
SET2(Boolean, fmi2Boolean, T_BOOL, s->i = value[k] != fmi2False)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]) {
    GUARD
    for (size_t k = 0; k < n; ++k) {
        if (!check(M, vr[k], T_STR, 0)) return fmi2Error;
        v[k] = M->buf[VR_SLOT[vr[k]]] ? M->buf[VR_SLOT[vr[k]]] : "";
    }
    return fmi2OK;
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    GUARD
    for (size_t k = 0; k < n; ++k) {
        if (!check(M, vr[k], T_STR, 1)) return fmi2Error;
        unsigned s = VR_SLOT[vr[k]];
        free(M->buf[s]);
        M->buf[s] = strdup(v[k] ? v[k] : "");
        M->len[s] = strlen(M->buf[s]);
    }
    return fmi2OK;
}

/* ---- model exchange */
fmi2Status fmi2EnterEventMode(fmi2Component c) { GUARD return fmi2OK; }
fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    GUARD
    h_event_update(M);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = M->terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = M->values_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = M->next_defined ? fmi2True : fmi2False;
    info->nextEventTime = M->next_time;
    return fmi2OK;
}
fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { GUARD return fmi2OK; }
fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean np, fmi2Boolean *ev,
                                       fmi2Boolean *term) {
    (void)np; GUARD *ev = fmi2False; *term = fmi2False; return fmi2OK;
}
fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { GUARD M->time = t; return fmi2OK; }
fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    GUARD return h_set_x(M, x, n) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    GUARD return h_get_x(M, x, n) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    GUARD return h_derivatives(M, dx, n) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    (void)z; GUARD return h_event_indicators(M, n) ? fmi2OK : fmi2Error;
}
fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    GUARD if (n != NX || NX == 0) { h_log(M, 3, "Invalid argument nx = %u", (unsigned)n);
                                    return fmi2Error; }
    for (size_t i = 0; i < n; ++i) x[i] = 1.0;
    return fmi2OK;
}

/* ---- co-simulation: a termination request is fmi2Discard + fmi2Terminated */
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean np) {
    (void)np; GUARD
    if (!h_fixed_step(M, h)) return fmi2Error;
    if (h_step(M, t, h)) return fmi2Discard;
    return fmi2OK;
}
fmi2Status fmi2CancelStep(fmi2Component c) { GUARD return fmi2Error; }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s; GUARD *v = fmi2OK; return fmi2OK;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    GUARD if (s != fmi2LastSuccessfulTime) return fmi2Error;
    *v = M->time; return fmi2OK;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s; (void)v; GUARD return fmi2Error;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    GUARD if (s != fmi2Terminated) return fmi2Error;
    *v = M->terminate ? fmi2True : fmi2False; return fmi2OK;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s; (void)v; GUARD return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; GUARD return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
    (void)vr; (void)n; (void)o; (void)v; GUARD return fmi2Error;
}
/* not supported (not declared in the model description either) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; GUARD return fmi2Error; }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) { (void)s; GUARD return fmi2Error; }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) { (void)s; GUARD return fmi2Error; }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s; (void)n; GUARD return fmi2Error; }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s; (void)b; (void)n; GUARD return fmi2Error; }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)s; (void)b; (void)n; GUARD return fmi2Error; }
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real du[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)du; (void)dz; GUARD return fmi2Error; }
