/* FMI-version-independent core of the fmuloop bundled FMUs (see fmu_core.h).
 *
 * Co-simulation (doStep): the FMU integrates its own ODE with the classical fixed-step RK4
 * method, holding the inputs constant over the communication step, or, when the importer
 * interpolates them, with the inputs at each stage time t_s: u(t_c) + du (t_s - t_c) from the
 * derivatives set by fmi2SetRealInputDerivatives (FMI 2; reset to zero after the step), or as
 * the importer sets them in the intermediate update it is called for at t_s (FMI 3).  The
 * step H is split into
 * n = ceil(H / cs_max_step) equal substeps (cs_max_step is a parameter, default 1e-3 s), so a
 * master stepping at 1 ms takes exactly one RK4 step per doStep, like the native block.
 * State events (models with event indicators): after each substep the indicators are checked
 * for a sign change (z > 0 -> z <= 0 or z < 0 -> z >= 0); the crossing is located by bisection
 * on the length of the RK4 step (to ~1e-13 s), the event is handled (model_event_update) and
 * the rest of the substep is integrated from the event.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include "fmu_core.h"

void core_log(ModelInstance *comp, Status status, const char *category, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    if (!comp->log) return;
    if (!comp->logging_on && status < ST_ERROR) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    for (char *p = buf; *p; ++p) if (*p == '%') *p = ' ';   /* loggers treat it as a format */
    comp->log(comp, status, category, buf);
}

void core_reset(ModelInstance *comp) {
    memcpy(comp->r, START_VALUES, sizeof(comp->r));
    memset(comp->aux, 0, sizeof(comp->aux));
    memset(comp->du, 0, sizeof(comp->du));
    comp->mode = MODE_INSTANTIATED;
    comp->values_changed = 0;
    comp->start_time = 0.0;
}

void core_get_states(const ModelInstance *comp, double *x) {
    for (int i = 0; i < NX; ++i) x[i] = comp->r[STATE_VRS[i]];
}

void core_set_states(ModelInstance *comp, const double *x) {
    for (int i = 0; i < NX; ++i) comp->r[STATE_VRS[i]] = x[i];
}

Status core_get_derivatives(ModelInstance *comp, double *dx) {
    double x[NX > 0 ? NX : 1], d[NX > 0 ? NX : 1];
    const char *why = model_failure(comp, comp->r[vr_time]);
    if (why) {
        core_log(comp, ST_ERROR, "logStatusError", "derivatives at t = %.17g: %s",
                 comp->r[vr_time], why);
        return ST_ERROR;
    }
    core_get_states(comp, x);
    model_derivatives(comp, comp->r[vr_time], x, d);
    for (int i = 0; i < NX; ++i) {
        comp->r[DER_VRS[i]] = d[i];
        if (dx) dx[i] = d[i];
    }
    return ST_OK;
}

void core_get_event_indicators(ModelInstance *comp, double *z) {
    double x[NX > 0 ? NX : 1];
    core_get_states(comp, x);
    model_event_indicators(comp, comp->r[vr_time], x, z);
}

Status core_get_real(ModelInstance *comp, unsigned vr, double *value) {
    if (vr >= NR) {
        core_log(comp, ST_ERROR, "logStatusError", "get: unknown value reference %u", vr);
        return ST_ERROR;
    }
    if (comp->mode == MODE_INITIALIZATION) model_initialize(comp);   /* calculated starts */
    if (VAR_KIND[vr] == KIND_DERIVATIVE && NX > 0) {
        if (core_get_derivatives(comp, NULL) != ST_OK) return ST_ERROR;
    }
    *value = comp->r[vr];
    return ST_OK;
}

Status core_set_real(ModelInstance *comp, unsigned vr, double value) {
    int ok;
    if (vr >= NR) {
        core_log(comp, ST_ERROR, "logStatusError", "set: unknown value reference %u", vr);
        return ST_ERROR;
    }
    switch (VAR_KIND[vr]) {
    case KIND_INPUT: case KIND_TUNABLE: ok = 1; break;
    case KIND_FIXED:
        ok = comp->mode == MODE_INSTANTIATED || comp->mode == MODE_INITIALIZATION; break;
    default: ok = 0;
    }
    if (!ok) {
        core_log(comp, ST_ERROR, "logStatusError",
                 "variable %s (value reference %u) cannot be set in this state", VAR_NAMES[vr], vr);
        return ST_ERROR;
    }
    comp->r[vr] = value;
    return ST_OK;
}

/* One classical RK4 step of length h from (t, x) into xn; inputs are held (read from r[]). */
static void rk4(const ModelInstance *comp, double t, const double *x, double h, double *xn) {
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX];
    int i;
    model_derivatives(comp, t, x, k1);
    for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
    model_derivatives(comp, t + 0.5 * h, xs, k2);
    for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
    model_derivatives(comp, t + 0.5 * h, xs, k3);
    for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
    model_derivatives(comp, t + h, xs, k4);
    for (i = 0; i < NX; ++i) xn[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

#if NZ == 0
/* The inputs at time ts of a step from tc (u_c: their values at tc). */
static void inputs_at(ModelInstance *comp, const double *u_c, double tc, double ts) {
    if (comp->intermediate) {
        comp->intermediate(comp, ts);
        return;
    }
    for (int i = 0; i < NU; ++i) comp->r[INPUT_VRS[i]] = u_c[i] + comp->du[i] * (ts - tc);
}

/* rk4() with the inputs moving over the step (inputs_at at each stage time). */
static void rk4_moving(ModelInstance *comp, const double *u_c, double tc, double t,
                       const double *x, double h, double *xn) {
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX];
    int i;
    inputs_at(comp, u_c, tc, t);
    model_derivatives(comp, t, x, k1);
    for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k1[i];
    inputs_at(comp, u_c, tc, t + 0.5 * h);
    model_derivatives(comp, t + 0.5 * h, xs, k2);
    for (i = 0; i < NX; ++i) xs[i] = x[i] + 0.5 * h * k2[i];
    model_derivatives(comp, t + 0.5 * h, xs, k3);
    for (i = 0; i < NX; ++i) xs[i] = x[i] + h * k3[i];
    inputs_at(comp, u_c, tc, t + h);
    model_derivatives(comp, t + h, xs, k4);
    for (i = 0; i < NX; ++i) xn[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}
#endif

static int inputs_move(const ModelInstance *comp) {
    if (comp->intermediate) return 1;
    for (int i = 0; i < NU; ++i) if (comp->du[i] != 0.0) return 1;
    return 0;
}

Status core_set_input_derivative(ModelInstance *comp, unsigned vr, double value) {
    for (int i = 0; i < NU; ++i) {
        if (INPUT_VRS[i] == vr) {
            comp->du[i] = value;
            return ST_OK;
        }
    }
    core_log(comp, ST_ERROR, "logStatusError", "value reference %u is no input: it has no "
             "input derivative", vr);
    return ST_ERROR;
}

#if NZ > 0
static int crossed(const double *z0, const double *z1) {
    for (int i = 0; i < NZ; ++i)
        if ((z0[i] > 0 && z1[i] <= 0) || (z0[i] < 0 && z1[i] >= 0)) return 1;
    return 0;
}

/* Integrate [t, t + h] from x with event location; on return x and r[] hold the end state. */
static void substep_with_events(ModelInstance *comp, double t, double h, double *x) {
    double xn[NX], z0[NZ], z1[NZ];
    int guard = 0;
    while (h > 0 && guard++ < 1000) {
        model_event_indicators(comp, t, x, z0);
        rk4(comp, t, x, h, xn);
        model_event_indicators(comp, t + h, xn, z1);
        if (!crossed(z0, z1)) {
            memcpy(x, xn, sizeof xn);
            return;
        }
        double lo = 0.0, hi = h;                 /* crossing within (lo, hi] */
        while (hi - lo > 1e-13 * (1.0 + fabs(t))) {
            double mid = 0.5 * (lo + hi);
            rk4(comp, t, x, mid, xn);
            model_event_indicators(comp, t + mid, xn, z1);
            if (crossed(z0, z1)) hi = mid; else lo = mid;
        }
        rk4(comp, t, x, hi, xn);
        memcpy(x, xn, sizeof xn);
        t += hi;
        h -= hi;
        comp->r[vr_time] = t;
        core_set_states(comp, x);
        model_event_update(comp);
        core_get_states(comp, x);
        core_log(comp, ST_OK, "logEvents", "state event at t = %.17g", t);
    }
}
#endif

Status core_do_step(ModelInstance *comp, double t, double H) {
    const char *why = model_failure(comp, t);
    if (why) {
        core_log(comp, ST_ERROR, "logStatusError", "doStep at t = %.17g: %s", t, why);
        return ST_ERROR;
    }
    if (H < 0) {
        core_log(comp, ST_ERROR, "logStatusError", "doStep: negative step size %g", H);
        return ST_ERROR;
    }
#if NX > 0
    double hmax = comp->r[vr_cs_max_step];
    if (!(hmax > 0)) {
        core_log(comp, ST_ERROR, "logStatusError", "cs_max_step must be > 0, got %g", hmax);
        return ST_ERROR;
    }
    long n = (long)ceil(H / hmax - 1e-9);
    if (n < 1) n = 1;
    double h = H / (double)n, x[NX], xn[NX];
    double u_c[NU > 0 ? NU : 1];
    const int moving = NZ == 0 && inputs_move(comp);   /* models with events hold them */
    for (int i = 0; i < NU; ++i) u_c[i] = comp->r[INPUT_VRS[i]];
    core_get_states(comp, x);
    for (long k = 0; k < n; ++k) {
        double tk = t + (double)k * h;
#if NZ > 0
        substep_with_events(comp, tk, h, x);
        (void)xn; (void)moving;
#else
        if (moving) rk4_moving(comp, u_c, t, tk, x, h, xn);
        else rk4(comp, tk, x, h, xn);
        memcpy(x, xn, sizeof xn);
#endif
    }
    core_set_states(comp, x);
    if (moving && !comp->intermediate) {      /* FMI 2: the inputs as set, derivatives spent */
        for (int i = 0; i < NU; ++i) comp->r[INPUT_VRS[i]] = u_c[i];
        memset(comp->du, 0, sizeof(comp->du));
    }
#endif
    comp->r[vr_time] = t + H;
    for (int i = 0; i < NX; ++i) {
        double v = comp->r[STATE_VRS[i]];
        if (!isfinite(v)) {
            core_log(comp, ST_ERROR, "logStatusError", "state %s is not finite at t = %.17g",
                     VAR_NAMES[STATE_VRS[i]], t + H);
            return ST_ERROR;
        }
    }
    return ST_OK;
}
