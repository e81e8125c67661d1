/* Modelled on 20-sim's FMI 2 export (a knuckle-boom crane): fmi2SetupExperiment resets every
 * parameter to the model's value (built with RESET_IN_SETUP), so a start value reaches the
 * model only if it is set after setupExperiment. The load follows its initial value:
 * x' = k (mt0_init - x), outputs mt0 = mt0_init and x. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { m->x[0] = 0.0; }
void model_outputs(Inst *m) { D(mt0) = D(mt0_init); D(x) = m->x[0]; D(der_x) = D(k) * (D(mt0_init) - m->x[0]); }
void model_derivatives(Inst *m, const double *x, double *dx) { dx[0] = D(k) * (D(mt0_init) - x[0]); }
void model_event(Inst *m) { (void)m; }
