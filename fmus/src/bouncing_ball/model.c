/* Bouncing ball:  h' = v,  v' = -g;  when h <= 0 (falling): h := 0, v := -e v.
 *
 * One event indicator z = h (ModelExchange: the importer locates h = 0; CoSimulation: fmi*DoStep
 * locates it by bisection, see fmu_core.c).  After a bounce with a rebound speed below v_min the
 * ball comes to rest (h = 0, v = 0, no acceleration), which avoids the Zeno accumulation of
 * bounces at t = t1 + 2 e v1 / (g (1 - e)); the indicator is then held at 1 (no more events).
 * The analytic bounce times are t1 = sqrt(2 h0 / g) (for v0 = 0) and
 * t_{k+1} = t_k + 2 e^k v1 / g with v1 = sqrt(2 g h0).
 */
#include <math.h>
#include <stddef.h>
#include "fmu_core.h"

#define R(name) (comp->r[vr_##name])
#define AT_REST (comp->aux[0])

void model_initialize(ModelInstance *comp) {
    R(h) = R(h0);
    R(v) = R(v0);
    AT_REST = 0.0;
}

void model_derivatives(const ModelInstance *comp, double t, const double *x, double *dx) {
    (void)t;
    dx[0] = AT_REST != 0.0 ? 0.0 : x[1];
    dx[1] = AT_REST != 0.0 ? 0.0 : -R(g);
}

void model_event_indicators(const ModelInstance *comp, double t, const double *x, double *z) {
    (void)t;
    z[0] = AT_REST != 0.0 ? 1.0 : x[0];
}

void model_event_update(ModelInstance *comp) {
    /* h <= 1e-9 m rather than h <= 0: an importer's event locator may stop just before the
       crossing (ModelExchange); doStep always stops just after it. */
    if (AT_REST == 0.0 && R(h) <= 1e-9 && R(v) < 0.0) {
        R(h) = 0.0;
        R(v) = -R(e) * R(v);
        if (R(v) < R(v_min)) {
            R(v) = 0.0;
            AT_REST = 1.0;
        }
        comp->values_changed = 1;
    }
}

const char *model_failure(const ModelInstance *comp, double t) {
    (void)comp; (void)t;
    return NULL;
}
