/* Test-FMU harness: a typed variable table (generated vars.h) under one FMI 2.0 or 3.0
 * wrapper (fmi2_harness.c / fmi3_harness.c). A model (one .c file) provides the hooks below.
 *
 * Every variable occupies VR_N[vr] consecutive slots of v[] (FMI 3 arrays: several); floats are
 * stored as double (.d), signed integers, booleans and enumerations as int64 (.i), unsigned
 * integers as uint64 (.u), Strings and Binaries in buf[]/len[]. Outputs are recomputed from
 * inputs, parameters and states by model_outputs() before every get.
 *
 * Behaviours of real exporters, switched on by preprocessor definitions of a test model:
 * RESET_IN_SETUP (fmi2SetupExperiment resets every start value, as 20-sim's FMUs do, so start
 * values set before it are lost), FIXED_STEP_ONLY (doStep refuses a communication step other
 * than the first, canHandleVariableCommunicationStepSize="false"). Every model refuses state
 * functions when it has no states, and event-indicator calls for more than the none it has
 * (calls with nz = 0 are counted in indicator_calls: fmpy's Euler makes them).
 */
#ifndef TEST_HARNESS_H
#define TEST_HARNESS_H
#include <stddef.h>
#include <stdint.h>

enum { T_REAL, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_INT, T_BOOL,
       T_ENUM, T_STR, T_BIN };
enum { K_NONE, K_INPUT, K_FIXED, K_TUNABLE };     /* who may set it, when */
typedef union { double d; int64_t i; uint64_t u; } Val;

#include "vars.h"       /* NVR, NSLOT, NX, VR_TYPE, VR_SLOT, VR_N, VR_KIND, S_<name>, starts */

typedef struct Inst {
    Val v[NSLOT];
    char *buf[NSLOT];
    size_t len[NSLOT];
    double x[NX > 0 ? NX : 1];
    double time;
    int is_cs, initialized, terminate, next_defined, values_changed;
    double next_time;
    double tolerance, stop_time, fixed_h;          /* as setupExperiment / enterInit gave them */
    int tol_defined, stop_defined;
    long indicator_calls;                          /* getEventIndicators with nz = 0 */
    char resources[1024];                          /* the resources folder, a path */
    char resource_uri[1024];                       /* as the importer gave it (FMI 2: a URI) */
    char name[128];
    void (*log)(struct Inst *, int status, const char *msg);
    void *env;
    const void *cb;
    void *logfn;
} Inst;

#define D(n) (m->v[S_##n].d)
#define I(n) (m->v[S_##n].i)
#define U(n) (m->v[S_##n].u)

/* model hooks */
int model_setup(Inst *m);                          /* after instantiate (resources); 0 = fail */
void model_init(Inst *m);                          /* exit initialization: states, next event */
void model_outputs(Inst *m);                       /* outputs from inputs/parameters/states */
void model_derivatives(Inst *m, const double *x, double *dx);
void model_event(Inst *m);                         /* a time event at m->time */

void h_log(Inst *m, int status, const char *fmt, ...);
void h_experiment(Inst *m, int tol_defined, double tol, double t0, int stop_defined, double stop);
int h_fixed_step(Inst *m, double h);               /* FIXED_STEP_ONLY: 0 if h differs */
void h_reset(Inst *m);
int h_time_event_due(const Inst *m, double t);
int h_step(Inst *m, double t, double h);          /* CS: integrate with time events; 1 = terminate */
/* ME: states in and out, derivatives, the event update (both wrappers); 0 = wrong size, or
 * any call at all when the model has no continuous states (nx = 0), as FMUs that refuse
 * "Invalid argument nx = 0" do: an importer must not call them then */
int h_set_x(Inst *m, const double *x, size_t n);
int h_get_x(const Inst *m, double *x, size_t n);
int h_derivatives(Inst *m, double *dx, size_t n);
int h_event_indicators(Inst *m, size_t n);         /* none: 0 unless n = 0 (counted) */
void h_event_update(Inst *m);
#endif
