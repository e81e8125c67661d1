#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L           /* strdup; also when built from sources/ */
#endif
/* FMI 3.0 wrapper of the test-FMU harness (ModelExchange and CoSimulation, arrays). */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#include "fmi3Functions.h"
#include "harness.h"

#define M ((Inst *)inst)
#define GUARD if (!inst) return fmi3Error;
#define NOPE(...) { (void)inst; return fmi3Error; }

static void log_fmi3(Inst *m, int status, const char *msg) {
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)m->logfn;
    if (cb) cb(m->env, (fmi3Status)status, "logAll", msg);
}

static Inst *make(fmi3String name, fmi3String token, fmi3String res, int cs, void *env, void *cb) {
    Inst *m = (Inst *)calloc(1, sizeof(Inst));
    if (!m) return NULL;
    strncpy(m->name, name ? name : "", sizeof m->name - 1);
    m->env = env;
    m->logfn = cb;
    m->log = log_fmi3;
    m->is_cs = cs;
    if (token && strcmp(token, GUID) != 0) { h_log(m, 3, "wrong token %s", token); free(m); return NULL; }
    strncpy(m->resources, res ? res : "", sizeof m->resources - 1);
    strncpy(m->resource_uri, res ? res : "", sizeof m->resource_uri - 1);
    h_reset(m);
    if (!model_setup(m)) { free(m); return NULL; }
    return m;
}

const char *fmi3GetVersion(void) { return fmi3Version; }
fmi3Status fmi3SetDebugLogging(fmi3Instance inst, fmi3Boolean on, size_t n, const fmi3String c[]) {
    (void)on; (void)n; (void)c; GUARD return fmi3OK;
}
fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String res,
                                          fmi3Boolean vis, fmi3Boolean lo,
                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback cb) {
    (void)vis; (void)lo;
    return make(name, token, res, 0, env, (void *)cb);
}
fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res,
                                         fmi3Boolean vis, fmi3Boolean lo, fmi3Boolean em,
                                         fmi3Boolean er, const fmi3ValueReference req[],
                                         size_t nreq, fmi3InstanceEnvironment env,
                                         fmi3LogMessageCallback cb,
                                         fmi3IntermediateUpdateCallback iu) {
    (void)vis; (void)lo; (void)em; (void)er; (void)req; (void)nreq; (void)iu;
    return make(name, token, res, 1, env, (void *)cb);
}
fmi3Instance fmi3InstantiateScheduledExecution(fmi3String a, fmi3String b, fmi3String c,
    fmi3Boolean d, fmi3Boolean e, fmi3InstanceEnvironment f, fmi3LogMessageCallback g,
    fmi3ClockUpdateCallback h, fmi3LockPreemptionCallback i, fmi3UnlockPreemptionCallback j) {
    (void)a; (void)b; (void)c; (void)d; (void)e; (void)f; (void)g; (void)h; (void)i; (void)j;
    return NULL;
}
void fmi3FreeInstance(fmi3Instance inst) {
    if (!inst) return;
    for (int s = 0; s < NSLOT; ++s) free(M->buf[s]);
    free(inst);
}
fmi3Status fmi3EnterInitializationMode(fmi3Instance inst, fmi3Boolean td, fmi3Float64 tol,
                                       fmi3Float64 t0, fmi3Boolean sd, fmi3Float64 stop) {
    GUARD h_experiment(M, td != fmi3False, tol, t0, sd != fmi3False, stop); return fmi3OK;
}
fmi3Status fmi3ExitInitializationMode(fmi3Instance inst) {
    GUARD model_init(M); M->initialized = 1; return fmi3OK;
}
fmi3Status fmi3EnterEventMode(fmi3Instance inst) { GUARD return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance inst) { GUARD return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance inst) { GUARD h_reset(M); return fmi3OK; }

static int check(Inst *m, fmi3ValueReference vr, int type, int set) {
    if (vr >= NVR || VR_TYPE[vr] != type) {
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

#define GET3(NAME, CT, TYPE, FIELD) \
fmi3Status fmi3Get##NAME(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, \
                         CT values[], size_t nv) { \
    size_t off = 0; GUARD model_outputs(M); \
    for (size_t k = 0; k < n; ++k) { \
        if (!check(M, vr[k], TYPE, 0)) return fmi3Error; \
        for (unsigned j = 0; j < VR_N[vr[k]]; ++j) { \
            if (off >= nv) return fmi3Error; \
            values[off++] = (CT)M->v[VR_SLOT[vr[k]] + j].FIELD; } } \
    return off == nv ? fmi3OK : fmi3Error; } \
fmi3Status fmi3Set##NAME(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, \
                         const CT values[], size_t nv) { \
    size_t off = 0; GUARD \
    for (size_t k = 0; k < n; ++k) { \
        if (!check(M, vr[k], TYPE, 1)) return fmi3Error; \
        for (unsigned j = 0; j < VR_N[vr[k]]; ++j) { \
            if (off >= nv) return fmi3Error; \
            M->v[VR_SLOT[vr[k]] + j].FIELD = values[off++]; } } \
    return off == nv ? fmi3OK : fmi3Error; }
GET3(Float64, fmi3Float64, T_REAL, d)
GET3(Float32, fmi3Float32, T_F32, d)
GET3(Int8, fmi3Int8, T_I8, i)
GET3(UInt8, fmi3UInt8, T_U8, u)
GET3(Int16, fmi3Int16, T_I16, i)
GET3(UInt16, fmi3UInt16, T_U16, u)
GET3(Int32, fmi3Int32, T_I32, i)
GET3(UInt32, fmi3UInt32, T_U32, u)
GET3(UInt64, fmi3UInt64, T_U64, u)
GET3(Boolean, fmi3Boolean, T_BOOL, i)

/* Int64 serves Int64 and Enumeration variables */
fmi3Status fmi3GetInt64(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                        fmi3Int64 values[], size_t nv) {
    size_t off = 0; GUARD model_outputs(M);
    for (size_t k = 0; k < n; ++k) {
        if (vr[k] >= NVR || (VR_TYPE[vr[k]] != T_I64 && VR_TYPE[vr[k]] != T_ENUM)) return fmi3Error;
        for (unsigned j = 0; j < VR_N[vr[k]]; ++j) {
            if (off >= nv) return fmi3Error;
            values[off++] = M->v[VR_SLOT[vr[k]] + j].i; } }
    return off == nv ? fmi3OK : fmi3Error;
}
fmi3Status fmi3SetInt64(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                        const fmi3Int64 values[], size_t nv) {
    size_t off = 0; GUARD
    for (size_t k = 0; k < n; ++k) {
        int t = vr[k] < NVR ? VR_TYPE[vr[k]] : -1;
        if ((t != T_I64 && t != T_ENUM) || !check(M, vr[k], t, 1)) return fmi3Error;
        for (unsigned j = 0; j < VR_N[vr[k]]; ++j) {
            if (off >= nv) return fmi3Error;
            M->v[VR_SLOT[vr[k]] + j].i = values[off++]; } }
    return off == nv ? fmi3OK : fmi3Error;
}

fmi3Status fmi3GetString(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                         fmi3String values[], size_t nv) {
    GUARD if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; ++k) {
        if (!check(M, vr[k], T_STR, 0)) return fmi3Error;
        values[k] = M->buf[VR_SLOT[vr[k]]] ? M->buf[VR_SLOT[vr[k]]] : "";
    }
    return fmi3OK;
}
fmi3Status fmi3SetString(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                         const fmi3String values[], size_t nv) {
    GUARD if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; ++k) {
        if (!check(M, vr[k], T_STR, 1)) return fmi3Error;
        unsigned s = VR_SLOT[vr[k]];
        free(M->buf[s]);
        M->buf[s] = strdup(values[k] ? values[k] : "");
        M->len[s] = strlen(M->buf[s]);
    }
    return fmi3OK;
}
fmi3Status fmi3GetBinary(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                         size_t sizes[], fmi3Binary values[], size_t nv) {
    GUARD if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; ++k) {
        if (!check(M, vr[k], T_BIN, 0)) return fmi3Error;
        values[k] = (fmi3Binary)M->buf[VR_SLOT[vr[k]]];
        sizes[k] = M->len[VR_SLOT[vr[k]]];
    }
    return fmi3OK;
}
fmi3Status fmi3SetBinary(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                         const size_t sizes[], const fmi3Binary values[], size_t nv) {
    GUARD if (nv != n) return fmi3Error;
    for (size_t k = 0; k < n; ++k) {
        if (!check(M, vr[k], T_BIN, 1)) return fmi3Error;
        unsigned s = VR_SLOT[vr[k]];
        free(M->buf[s]);
        M->buf[s] = (char *)malloc(sizes[k] ? sizes[k] : 1);
        memcpy(M->buf[s], values[k], sizes[k]);
        M->len[s] = sizes[k];
    }
    return fmi3OK;
}

/* ---- events and model exchange */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance inst, fmi3Boolean *need, fmi3Boolean *term,
                                    fmi3Boolean *nom, fmi3Boolean *vals, fmi3Boolean *defined,
                                    fmi3Float64 *next) {
    GUARD
    h_event_update(M);
    *need = fmi3False;
    *term = M->terminate ? fmi3True : fmi3False;
    *nom = fmi3False;
    *vals = M->values_changed ? fmi3True : fmi3False;
    *defined = M->next_defined ? fmi3True : fmi3False;
    *next = M->next_time;
    return fmi3OK;
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance inst) { GUARD return fmi3OK; }
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance inst, fmi3Boolean np, fmi3Boolean *ev,
                                       fmi3Boolean *term) {
    (void)np; GUARD *ev = fmi3False; *term = fmi3False; return fmi3OK;
}
fmi3Status fmi3SetTime(fmi3Instance inst, fmi3Float64 t) { GUARD M->time = t; return fmi3OK; }
fmi3Status fmi3SetContinuousStates(fmi3Instance inst, const fmi3Float64 x[], size_t n) {
    GUARD return h_set_x(M, x, n) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance inst, fmi3Float64 x[], size_t n) {
    GUARD return h_get_x(M, x, n) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance inst, fmi3Float64 dx[], size_t n) {
    GUARD return h_derivatives(M, dx, n) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance inst, fmi3Float64 z[], size_t n) {
    (void)z; GUARD return h_event_indicators(M, n) ? fmi3OK : fmi3Error;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance inst, fmi3Float64 x[], size_t n) {
    GUARD if (n != NX || NX == 0) { h_log(M, 3, "Invalid argument nx = %u", (unsigned)n);
                                    return fmi3Error; }
    for (size_t i = 0; i < n; ++i) x[i] = 1.0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance inst, size_t *n) { GUARD *n = 0; return fmi3OK; }
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance inst, size_t *n) { GUARD *n = NX; return fmi3OK; }

/* ---- co-simulation */
fmi3Status fmi3EnterStepMode(fmi3Instance inst) { GUARD return fmi3OK; }
fmi3Status fmi3DoStep(fmi3Instance inst, fmi3Float64 t, fmi3Float64 h, fmi3Boolean np,
                      fmi3Boolean *ev, fmi3Boolean *term, fmi3Boolean *early, fmi3Float64 *last) {
    (void)np; GUARD
    if (!h_fixed_step(M, h)) return fmi3Error;
    *ev = fmi3False; *early = fmi3False;
    *term = h_step(M, t, h) ? fmi3True : fmi3False;
    *last = M->time;
    return fmi3OK;
}

/* ---- not supported (not declared in the model descriptions) */
fmi3Status fmi3GetClock(fmi3Instance inst, const fmi3ValueReference vr[], size_t n, fmi3Clock v[])
    { (void)vr; (void)n; (void)v; NOPE() }
fmi3Status fmi3SetClock(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
                        const fmi3Clock v[]) { (void)vr; (void)n; (void)v; NOPE() }
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance inst, fmi3ValueReference vr, size_t *n)
    { (void)vr; (void)n; NOPE() }
fmi3Status fmi3GetVariableDependencies(fmi3Instance inst, fmi3ValueReference d, size_t a[],
    fmi3ValueReference b[], size_t c[], fmi3DependencyKind k[], size_t n)
    { (void)d; (void)a; (void)b; (void)c; (void)k; (void)n; NOPE() }
fmi3Status fmi3GetFMUState(fmi3Instance inst, fmi3FMUState *s) { (void)s; NOPE() }
fmi3Status fmi3SetFMUState(fmi3Instance inst, fmi3FMUState s) { (void)s; NOPE() }
fmi3Status fmi3FreeFMUState(fmi3Instance inst, fmi3FMUState *s) { (void)s; NOPE() }
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance inst, fmi3FMUState s, size_t *n)
    { (void)s; (void)n; NOPE() }
fmi3Status fmi3SerializeFMUState(fmi3Instance inst, fmi3FMUState s, fmi3Byte b[], size_t n)
    { (void)s; (void)b; (void)n; NOPE() }
fmi3Status fmi3DeserializeFMUState(fmi3Instance inst, const fmi3Byte b[], size_t n, fmi3FMUState *s)
    { (void)s; (void)b; (void)n; NOPE() }
#define NO_DER(fn) \
fmi3Status fn(fmi3Instance inst, const fmi3ValueReference u[], size_t nu, \
              const fmi3ValueReference k[], size_t nk, const fmi3Float64 s[], size_t ns, \
              fmi3Float64 r[], size_t nr) \
    { (void)u; (void)nu; (void)k; (void)nk; (void)s; (void)ns; (void)r; (void)nr; NOPE() }
NO_DER(fmi3GetDirectionalDerivative)
NO_DER(fmi3GetAdjointDerivative)
fmi3Status fmi3EnterConfigurationMode(fmi3Instance inst) NOPE()
fmi3Status fmi3ExitConfigurationMode(fmi3Instance inst) NOPE()
fmi3Status fmi3GetIntervalDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    fmi3Float64 iv[], fmi3IntervalQualifier q[]) { (void)vr; (void)n; (void)iv; (void)q; NOPE() }
fmi3Status fmi3GetIntervalFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    fmi3UInt64 c[], fmi3UInt64 r[], fmi3IntervalQualifier q[])
    { (void)vr; (void)n; (void)c; (void)r; (void)q; NOPE() }
fmi3Status fmi3GetShiftDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    fmi3Float64 s[]) { (void)vr; (void)n; (void)s; NOPE() }
fmi3Status fmi3GetShiftFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    fmi3UInt64 c[], fmi3UInt64 r[]) { (void)vr; (void)n; (void)c; (void)r; NOPE() }
fmi3Status fmi3SetIntervalDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    const fmi3Float64 iv[]) { (void)vr; (void)n; (void)iv; NOPE() }
fmi3Status fmi3SetIntervalFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    const fmi3UInt64 c[], const fmi3UInt64 r[]) { (void)vr; (void)n; (void)c; (void)r; NOPE() }
fmi3Status fmi3SetShiftDecimal(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    const fmi3Float64 s[]) { (void)vr; (void)n; (void)s; NOPE() }
fmi3Status fmi3SetShiftFraction(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    const fmi3UInt64 c[], const fmi3UInt64 r[]) { (void)vr; (void)n; (void)c; (void)r; NOPE() }
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance inst) { GUARD return fmi3OK; }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance inst, const fmi3ValueReference vr[], size_t n,
    const fmi3Int32 o[], fmi3Float64 v[], size_t nv)
    { (void)vr; (void)n; (void)o; (void)v; (void)nv; NOPE() }
fmi3Status fmi3ActivateModelPartition(fmi3Instance inst, fmi3ValueReference c, fmi3Float64 t)
    { (void)c; (void)t; NOPE() }
