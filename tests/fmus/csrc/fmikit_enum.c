/* Modelled on Simulink FMI Kit 2.7 and Hopsan 2.22 exports whose model descriptions break
 * rules fmpy checks: the Enumeration input `mode` is declared continuous (FMI Kit), the output
 * q has the unit m3/s that no UnitDefinitions declare (Hopsan). q = mode * u, y = gain * u. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) { D(q) = (double)I(mode) * D(u); D(y) = D(gain) * D(u); }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
