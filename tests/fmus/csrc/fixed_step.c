/* A co-simulation slave with a fixed communication step (built with FIXED_STEP_ONLY, model
 * description canHandleVariableCommunicationStepSize="false"): doStep with any other step than
 * the first is an error. x' = u - x, output x. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { m->x[0] = D(x0); }
void model_outputs(Inst *m) { D(x) = m->x[0]; D(der_x) = D(u) - m->x[0]; }
void model_derivatives(Inst *m, const double *x, double *dx) { dx[0] = D(u) - x[0]; }
void model_event(Inst *m) { (void)m; }
