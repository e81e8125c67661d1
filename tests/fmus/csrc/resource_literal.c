/* resource_gain as exporters write it that take fmuResourceLocation literally: "file://" cut
 * off, no %-escape decoded (PythonFMU's export does so). Under a folder whose URI needs escapes
 * ("results (v2)" is file:///.../results%20%28v2%29) the file is not found: instantiate fails. */
#include <stdio.h>
#include <string.h>
#include "harness.h"

static char literal[1100];

static const char *literal_dir(Inst *m) {
    const char *p = m->resource_uri;
    if (strncmp(p, "file://", 7) == 0) p += 7;
    size_t n = strlen(p);
    snprintf(literal, sizeof literal, "%s%s", p, n && p[n - 1] == '/' ? "" : "/");
    return literal;
}

#define RESOURCE_DIR literal_dir
#include "resource_gain.c"
