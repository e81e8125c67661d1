/* Version-free parts of the test-FMU harness (see harness.h). */
#ifndef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L           /* strdup; also when built from sources/ */
#endif
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "harness.h"

void h_log(Inst *m, int status, const char *fmt, ...) {
    char msg[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    for (char *p = msg; *p; ++p) if (*p == '%') *p = ' ';
    if (m->log) m->log(m, status, msg);
}

void h_experiment(Inst *m, int tol_defined, double tol, double t0, int stop_defined,
                  double stop) {
    m->tol_defined = tol_defined;
    m->tolerance = tol_defined ? tol : 0.0;
    m->stop_defined = stop_defined;
    m->stop_time = stop_defined ? stop : 0.0;
    m->time = t0;
}

int h_fixed_step(Inst *m, double h) {
#ifdef FIXED_STEP_ONLY
    if (m->fixed_h == 0.0) m->fixed_h = h;
    if (fabs(h - m->fixed_h) > 1e-12 * m->fixed_h) {
        h_log(m, 3, "fixed communication step %g s, doStep was asked for %g s", m->fixed_h, h);
        return 0;
    }
#else
    (void)m; (void)h;
#endif
    return 1;
}

void h_reset(Inst *m) {
    for (int s = 0; s < NSLOT; ++s) { free(m->buf[s]); m->buf[s] = NULL; m->len[s] = 0; }
    set_starts(m);
    memset(m->x, 0, sizeof m->x);
    m->time = 0.0;
    m->terminate = m->next_defined = m->values_changed = m->initialized = 0;
}

int h_time_event_due(const Inst *m, double t) {
    return m->next_defined && t >= m->next_time - 1e-9 * (1.0 + fabs(m->next_time));
}

static void rk4(Inst *m, double t, double h) {
#if NX > 0
    double k1[NX], k2[NX], k3[NX], k4[NX], xs[NX];
    int i;
    model_derivatives(m, m->x, k1);
    for (i = 0; i < NX; ++i) xs[i] = m->x[i] + 0.5 * h * k1[i];
    model_derivatives(m, xs, k2);
    for (i = 0; i < NX; ++i) xs[i] = m->x[i] + 0.5 * h * k2[i];
    model_derivatives(m, xs, k3);
    for (i = 0; i < NX; ++i) xs[i] = m->x[i] + h * k3[i];
    model_derivatives(m, xs, k4);
    for (i = 0; i < NX; ++i) m->x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
#else
    (void)m; (void)h;
#endif
    (void)t;
}

/* Integrate [t, t + h] (RK4, one step per stretch between events), handling time events on
 * the way (also one at t + h); returns 1 if the model asked to terminate (m->time is then the
 * event time). */
int h_step(Inst *m, double t, double h) {
    double tend = t + h;
    m->time = t;
    for (int guard = 0; guard < 100000; ++guard) {
        int ev = m->next_defined && m->next_time <= tend + 1e-9 * (1.0 + fabs(tend));
        double to = ev ? fmin(m->next_time, tend) : tend;
        if (to > m->time) rk4(m, m->time, to - m->time);
        m->time = to;
        if (ev) {
            model_event(m);
            if (m->terminate) return 1;
        }
        if (m->time >= tend - 1e-12 * (1.0 + fabs(tend))) break;
    }
    m->time = tend;
    return 0;
}

static int nx_ok(const Inst *m, size_t n) {
    if (n != NX || NX == 0) {
        h_log((Inst *)m, 3, "Invalid argument nx = %u (the model has %u continuous states)",
              (unsigned)n, (unsigned)NX);
        return 0;
    }
    return 1;
}

int h_event_indicators(Inst *m, size_t n) {
    if (n != 0) {
        h_log(m, 3, "Invalid argument nz = %u (the model has no event indicators)", (unsigned)n);
        return 0;
    }
    m->indicator_calls += 1;          /* tolerated with nz = 0 (fmpy's Euler asks), counted */
    return 1;
}

int h_set_x(Inst *m, const double *x, size_t n) {
    if (!nx_ok(m, n)) return 0;
    for (size_t i = 0; i < n; ++i) m->x[i] = x[i];
    return 1;
}

int h_get_x(const Inst *m, double *x, size_t n) {
    if (!nx_ok(m, n)) return 0;
    for (size_t i = 0; i < n; ++i) x[i] = m->x[i];
    return 1;
}

int h_derivatives(Inst *m, double *dx, size_t n) {
    if (!nx_ok(m, n)) return 0;
#if NX > 0
    model_derivatives(m, m->x, dx);
#else
    (void)dx;
#endif
    return 1;
}

void h_event_update(Inst *m) {
    m->values_changed = 0;
    if (h_time_event_due(m, m->time)) model_event(m);
}
