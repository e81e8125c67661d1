/* A first-order lag with a feedthrough output, for the SSP/OSP import tests:
 * x' = (k u - x) / tau, x(0) = x0; outputs x (the state), y = k u + bias (direct feedthrough)
 * and k_out = k (the parameter as it reached the FMU). */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { m->x[0] = D(x0); }
void model_outputs(Inst *m) {
    D(x) = m->x[0];
    D(y) = D(k) * D(u) + D(bias);
    D(k_out) = D(k);
    D(der_x) = (D(k) * D(u) - m->x[0]) / D(tau);
}
void model_derivatives(Inst *m, const double *x, double *dx) {
    dx[0] = (D(k) * D(u) - x[0]) / D(tau);
}
void model_event(Inst *m) { (void)m; }
