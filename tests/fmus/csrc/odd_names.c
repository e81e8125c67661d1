/* Variables named as Modelica and 20-sim tools name them (brackets, dots) and as no YAML
 * writer may leave unquoted (a colon and blank, quotes, a hash): outputs p_Crane.e[1] =
 * gain.k * u[1], "a: b" = u[1] + 1, 'it's "q"' = -u[1], "x y #c" = gain.k. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) {
    D(p_Crane_e_1) = D(gain_k) * D(u_1);
    D(a__b) = D(u_1) + 1.0;
    D(it_s__q) = -D(u_1);
    D(x_y__c) = D(gain_k);
}
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
