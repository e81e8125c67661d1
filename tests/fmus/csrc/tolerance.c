/* Reports what the importer handed to fmi2SetupExperiment / fmi3EnterInitializationMode:
 * tol_seen = the relative tolerance (-1 if not defined), stop_seen = the stop time (-1 if not
 * defined), like FMUs whose internal solver takes the default experiment's tolerance (Dymola). */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) {
    D(tol_seen) = m->tol_defined ? m->tolerance : -1.0;
    D(stop_seen) = m->stop_defined ? m->stop_time : -1.0;
}
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
