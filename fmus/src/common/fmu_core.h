/* fmuloop bundled FMUs: the FMI-version-independent core.
 *
 * Every bundled model is one model.c (equations only) plus this core (fmu_core.c: state
 * handling, fixed-step RK4 co-simulation with event location) plus one thin wrapper per FMI
 * version (fmi2_wrapper.c, fmi3_wrapper.c).  The variables (value references, start values,
 * which ones are states / derivatives / event indicators) come from the model's model.json:
 * fmuloop/fmus/build.py generates "model_vars.h" from it next to the compiled sources, and the
 * same file generates modelDescription.xml, so the XML and the C code cannot disagree.
 *
 * Every Real/Float64 variable lives in comp->r[vr]; value reference 0 is the time.
 */
#ifndef FMULOOP_FMU_CORE_H
#define FMULOOP_FMU_CORE_H

#include <stddef.h>
#include "model_vars.h"   /* generated: NR, NX, NZ, vr_* defines, START_VALUES, ... */

#define N_AUX 4           /* private discrete state of a model (not exposed) */

typedef enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3, ST_FATAL = 4 } Status;

typedef enum {
    MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_EVENT, MODE_CONTINUOUS, MODE_STEP,
    MODE_TERMINATED, MODE_ERROR
} Mode;

struct ModelInstance;
typedef void (*CoreLogger)(struct ModelInstance *comp, Status status, const char *category,
                           const char *message);

typedef struct ModelInstance {
    double r[NR];             /* all Real variables by value reference; r[0] is the time */
    double aux[N_AUX];        /* model-private discrete state (e.g. "ball at rest") */
    double du[NU > 0 ? NU : 1];   /* CS: first derivatives of the inputs (INPUT_VRS order) */
    Mode mode;
    int is_cs;                /* instantiated for co-simulation */
    int logging_on;
    int values_changed;       /* set by model_event_update: continuous states were reset */
    double start_time;
    char instance_name[128];
    CoreLogger log;           /* set by the FMI wrapper */
    /* CS, FMI 3: called at every RK4 stage time inside doStep so that the importer sets the
     * inputs there (intermediate update); NULL when the importer does not interpolate */
    void (*intermediate)(struct ModelInstance *comp, double t);
    void *env;                /* FMI environment (callbacks) for the wrapper's logger */
    const void *fmi_callbacks;
} ModelInstance;

/* --- model.c provides these ------------------------------------------------------------ */
/* Start values were copied into r[]; set the continuous states from their start parameters. */
void model_initialize(ModelInstance *comp);
/* dx = f(t, x, inputs, parameters); x and dx have NX entries (not the r[] slots). */
void model_derivatives(const ModelInstance *comp, double t, const double *x, double *dx);
/* z = event indicators at (t, x); NZ entries. */
void model_event_indicators(const ModelInstance *comp, double t, const double *x, double *z);
/* Handle an event at the current r[] state; set comp->values_changed if states were reset. */
void model_event_update(ModelInstance *comp);
/* Return a message if the model refuses to go on at time t (faulty_robot), else NULL. */
const char *model_failure(const ModelInstance *comp, double t);

/* --- fmu_core.c ----------------------------------------------------------------------- */
void core_reset(ModelInstance *comp);
void core_get_states(const ModelInstance *comp, double *x);
void core_set_states(ModelInstance *comp, const double *x);
Status core_get_derivatives(ModelInstance *comp, double *dx);   /* also fills der vars in r[] */
void core_get_event_indicators(ModelInstance *comp, double *z);
Status core_get_real(ModelInstance *comp, unsigned vr, double *value);
Status core_set_real(ModelInstance *comp, unsigned vr, double value);
Status core_do_step(ModelInstance *comp, double t, double h);
/* CS, FMI 2: the first derivative of the input with value reference vr (held until the next
 * doStep ends); ST_ERROR if vr is no input. */
Status core_set_input_derivative(ModelInstance *comp, unsigned vr, double value);
void core_log(ModelInstance *comp, Status status, const char *category, const char *fmt, ...);

#endif
