/* A stair without continuous states (like the Reference FMUs' Stair): counter = k at
 * t = k * period, driven by time events only; nx = 0, so every state function refuses;
 * indicator_calls counts getEventIndicators calls with nz = 0. */
#include "harness.h"

int model_setup(Inst *m) { (void)m; return 1; }
void model_init(Inst *m) { I(counter) = 1; m->next_defined = 1; m->next_time = D(period); }
void model_outputs(Inst *m) { I(indicator_calls) = m->indicator_calls; }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) {
    I(counter) += 1;
    m->next_time += D(period);
}
