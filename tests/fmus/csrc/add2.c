/* y = k1 u1 + k2 u2 (direct feedthrough), as OMSimulator's test component addP; k1_out and
 * k2_out show the parameters as they reached the FMU. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) {
    D(y) = D(k1) * D(u1) + D(k2) * D(u2);
    D(k1_out) = D(k1);
    D(k2_out) = D(k2);
}
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
