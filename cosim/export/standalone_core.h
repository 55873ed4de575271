/* The FMI-version-free core of a standalone cosim FMU (cosim/export/standalone.py): the
 * instance, its snapshot, and the value and step logic over the block's two kernels
 * kernel_outputs(p, x, u, y) and kernel_advance(p, x, u, t, h) (cosim/kernel.py).  The FMI 3.0
 * and 2.0 layers (standalone_fmi3.c, standalone_fmi2.c) only translate calls to these.
 * "model.h" (generated per block) holds the sizes, the baked parameter vector p, the initial
 * state x0, the input start values and the value reference layout:
 *
 *   vr 0                         time (FMI 3.0's independent variable)
 *   vr 1 .. N_PAR                the block's parameters (constants, baked at export)
 *   vr VR_INPUT + k, k < N_U     input k        -> u[k]
 *   vr VR_OUTPUT + k, k < N_Y    output k       -> y[k]
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "standalone_nrt.h"

enum { STATUS_OK = 0, STATUS_ERROR = 3 }; /* the same numbers in FMI 2.0 and 3.0 */

typedef struct {
    double time;
    double x[N_X > 0 ? N_X : 1];
    double u[N_U > 0 ? N_U : 1];
} Snapshot;

typedef struct Instance Instance;
typedef void LogFunction(Instance *m, int status, const char *category, const char *text);

struct Instance {
    Snapshot now;
    double p[N_P > 0 ? N_P : 1];
    double y[N_Y > 0 ? N_Y : 1];
    int outputs_valid;
    int logging_on;
    int terminated;
    char *name;
    LogFunction *log; /* the FMI layer's: it calls the host's logger */
    const void *host; /* the FMI layer's callbacks / environment */
    void *host_environment;
};

static void log_message(Instance *m, int status, const char *category, const char *fmt, ...) {
    char text[512];
    va_list args;
    if (!m->log || (!m->logging_on && status == STATUS_OK)) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    m->log(m, status, category, text);
}

static Instance *new_instance(const char *name, int logging_on, LogFunction *log,
                              const void *host, void *host_environment) {
    Instance *m = calloc(1, sizeof(Instance));
    if (!m) return NULL;
    m->name = strdup(name ? name : MODEL_NAME);
    m->logging_on = logging_on;
    m->log = log;
    m->host = host;
    m->host_environment = host_environment;
    return m;
}

static void free_instance(Instance *m) {
    if (!m) return;
    free(m->name);
    free(m);
}

static void reset_instance(Instance *m) {
    memcpy(m->p, P_BAKED, sizeof(double) * N_P);
    memcpy(m->now.x, X_START, sizeof(double) * N_X);
    memcpy(m->now.u, U_START, sizeof(double) * N_U);
    m->now.time = 0.0;
    m->outputs_valid = 0;
    m->terminated = 0;
}

static int refresh_outputs(Instance *m) {
    if (m->outputs_valid) return 1;
    kernel_failed = 0;
    kernel_outputs(m->p, m->now.x, m->now.u, m->y);
    if (kernel_failed) {
        log_message(m, STATUS_ERROR, "logStatusError", "%s: the outputs kernel failed", m->name);
        return 0;
    }
    m->outputs_valid = 1;
    return 1;
}

/* advance from t by h; STATUS_ERROR (the state is then not trusted) on a failing kernel */
static int step(Instance *m, double t, double h) {
    int k;
    if (m->terminated) {
        log_message(m, STATUS_ERROR, "logStatusError", "%s: doStep after terminate", m->name);
        return STATUS_ERROR;
    }
    if (!(h > 0)) {
        log_message(m, STATUS_ERROR, "logStatusError",
                    "%s: communicationStepSize %g must be > 0", m->name, h);
        return STATUS_ERROR;
    }
    kernel_failed = 0;
    kernel_advance(m->p, m->now.x, m->now.u, t, h);
    m->outputs_valid = 0;
    /* a NaN is a failure; an infinite entry is legitimate (a node's next event at +inf) */
    for (k = 0; k < N_X; k++) kernel_failed |= isnan(m->now.x[k]);
    if (kernel_failed) {
        log_message(m, STATUS_ERROR, "logStatusError",
                    "%s: the step from t = %g s by %g s failed (a NaN in the state or a failing "
                    "kernel)", m->name, t, h);
        return STATUS_ERROR;
    }
    m->now.time = t + h;
    log_message(m, STATUS_OK, "logEvents", "%s: step to t = %.17g s", m->name, m->now.time);
    return STATUS_OK;
}

static int get_reals(Instance *m, const unsigned int vrs[], size_t n, double values[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        unsigned int vr = vrs[i];
        if (vr == 0) values[i] = m->now.time;
        else if (vr <= N_PAR) values[i] = PARAMETER_VALUES[vr - 1];
        else if (vr >= VR_INPUT && vr < VR_INPUT + N_U) values[i] = m->now.u[vr - VR_INPUT];
        else if (vr >= VR_OUTPUT && vr < VR_OUTPUT + N_Y) {
            if (!refresh_outputs(m)) return STATUS_ERROR;
            values[i] = m->y[vr - VR_OUTPUT];
        } else {
            log_message(m, STATUS_ERROR, "logStatusError", "%s: unknown value reference %u",
                        m->name, vr);
            return STATUS_ERROR;
        }
    }
    return STATUS_OK;
}

static int set_reals(Instance *m, const unsigned int vrs[], size_t n, const double values[]) {
    size_t i;
    for (i = 0; i < n; i++) {
        unsigned int vr = vrs[i];
        if (vr < VR_INPUT || vr >= VR_INPUT + N_U) {
            log_message(m, STATUS_ERROR, "logStatusError",
                        "%s: value reference %u is not an input (parameters are baked at "
                        "export)", m->name, vr);
            return STATUS_ERROR;
        }
        m->now.u[vr - VR_INPUT] = values[i];
        m->outputs_valid = 0;
    }
    return STATUS_OK;
}

/* -- FMU state: the state vector, the inputs and the time ------------------------------- */
static int get_state(Instance *m, void **state) {
    Snapshot *s = *state ? *state : malloc(sizeof(Snapshot));
    if (!s) return STATUS_ERROR;
    *s = m->now;
    *state = s;
    return STATUS_OK;
}

static int set_state(Instance *m, const void *state) {
    if (!state) return STATUS_ERROR;
    m->now = *(const Snapshot *)state;
    m->outputs_valid = 0;
    return STATUS_OK;
}

static int free_state(void **state) {
    free(*state);
    *state = NULL;
    return STATUS_OK;
}

static int serialize_state(const void *state, unsigned char bytes[], size_t size) {
    if (size < sizeof(Snapshot)) return STATUS_ERROR;
    memcpy(bytes, state, sizeof(Snapshot));
    return STATUS_OK;
}

static int deserialize_state(const unsigned char bytes[], size_t size, void **state) {
    Snapshot *s;
    if (size != sizeof(Snapshot)) return STATUS_ERROR;
    s = malloc(sizeof(Snapshot));
    if (!s) return STATUS_ERROR;
    memcpy(s, bytes, sizeof(Snapshot));
    *state = s;
    return STATUS_OK;
}
