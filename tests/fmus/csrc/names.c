/* Variable names as Modelica, 20-sim and fmuloop's own exports write them: array elements,
 * dots, quotes, spaces, der(...), YAML words and numbers, non-ASCII (flat naming):
 * der(x y) = -a.b'c * (x y) + p_Crane.e[1] * u[1]; yes = 2 (x y); 1e3 = p_Crane.e[1];
 * #n = u[1]; ü = a.b'c. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { m->x[0] = D(x0); }
void model_outputs(Inst *m) {
    D(x_y) = m->x[0];
    D(der_x_y) = -D(a_b_c) * m->x[0] + D(p_Crane_e_1) * D(u_1);
    D(yes) = 2.0 * m->x[0];
    D(1e3) = D(p_Crane_e_1);
    D(n) = D(u_1);
    D(u00fc) = D(a_b_c);
}
void model_derivatives(Inst *m, const double *x, double *dx) {
    dx[0] = -D(a_b_c) * x[0] + D(p_Crane_e_1) * D(u_1);
}
void model_event(Inst *m) { (void)m; }
