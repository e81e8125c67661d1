/* A first-order lag x' = u - x (y = x) that answers one kind of call with a chosen status
 * from a chosen time on, as exporters' FMUs do when they warn, refuse or fail: status 1
 * warning (the call does its work), 2 discard, 3 error, 4 fatal (the call does nothing), each
 * with a logged message. where: 0 the derivatives (model exchange), 1 getting the outputs,
 * 2 doStep (co-simulation). Built with STATUS_HOOK, which makes the harness ask
 * model_status. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { m->x[0] = 0.0; }
void model_outputs(Inst *m) { D(y) = m->x[0]; }
void model_derivatives(Inst *m, const double *x, double *dx) { dx[0] = D(u) - x[0]; }
void model_event(Inst *m) { (void)m; }

int model_status(Inst *m, int where) {
    static const char *label[] = {"ok", "warning", "discard", "error", "fatal"};
    int s = (int)I(status);
    if (where != (int)I(where) || m->time < D(status_time) || s < 1 || s > 4) return 0;
    h_log(m, s, "%s on purpose at t = %.6g (where %d)", label[s], m->time, where);
    return s;
}
