/* Broken native code at instantiation: with crash = 1 (its start value) the model raises
 * SIGSEGV when it is instantiated (as a crashing exporter's FMU does before any step); y = 1. */
#include <signal.h>
#include "harness.h"

int model_setup(Inst *m) { if (D(crash) > 0.5) raise(SIGSEGV); return 1; }
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) { D(y) = 1.0; }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
