/* Reads its gain from resources/gain.txt at instantiation: y = gain * u, gain_read = gain.
 * A missing or unreadable file makes fmi*Instantiate fail with a logged message. */
#include <stdio.h>
#include <string.h>
#include "harness.h"

#ifndef RESOURCE_DIR                /* the resources folder, ending in '/' */
#define RESOURCE_DIR(m) ((m)->resources)
#endif

int model_setup(Inst *m) {
    char path[1200];
    snprintf(path, sizeof path, "%sgain.txt", RESOURCE_DIR(m));
    FILE *f = fopen(path, "r");
    double g;
    if (!f || fscanf(f, "%lf", &g) != 1) {
        h_log(m, 3, "cannot read the resource %s", path);
        if (f) fclose(f);
        return 0;
    }
    fclose(f);
    D(gain) = g;
    return 1;
}
void model_init(Inst *m) { (void)m; }
void model_outputs(Inst *m) { D(y) = D(gain) * D(u); D(gain_read) = D(gain); }
void model_derivatives(Inst *m, const double *x, double *dx) { (void)m; (void)x; (void)dx; }
void model_event(Inst *m) { (void)m; }
