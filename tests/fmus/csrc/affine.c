/* Affine direct feedthrough y = a u + b + c t: an FMU whose output depends on its input at
 * the same instant, for algebraic loops through FMU ports (no states). */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { (void)m; }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
void model_outputs(Inst *m) { D(y) = D(a) * D(u) + D(b) + D(c) * m->time; }
