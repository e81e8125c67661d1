/* resource_gain as exporters write it that take fmuResourceLocation literally: "file://" cut
 * off, no %-escape decoded (PythonFMU's export does so). Under a folder whose URI needs escapes
 * ("results (v2)" is file:///.../results%20%28v2%29) the file is not found: instantiate fails. */
#include <stdio.h>
#include <string.h>
#include "harness.h"

int model_setup(Inst *m) {
    const char *p = m->resource_uri;
    if (strncmp(p, "file://", 7) == 0) p += 7;
    char path[1200];
    size_t n = strlen(p);
    snprintf(path, sizeof path, "%s%sgain.txt", p, n && p[n - 1] == '/' ? "" : "/");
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
