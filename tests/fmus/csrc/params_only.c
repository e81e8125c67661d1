/* Parameters and nothing else: no inputs, no outputs, no states (for `fmu info`). */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) { (void)m; }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
