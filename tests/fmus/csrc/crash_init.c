/* Broken native code at initialization: with crash = 1 the model raises SIGSEGV when it
 * leaves initialization mode (as a crashing exporter's FMU does before any step); y = 1. */
#include <signal.h>
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { if (D(crash) > 0.5) raise(SIGSEGV); }
void model_outputs(Inst *m) { D(y) = 1.0; }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
