/* FMI 3.0 co-simulation layer of a standalone cosim FMU (cosim/export/standalone.py).
 *
 * The physics are the block's two compiled kernels (cosim/kernel.py), linked in as object
 * code: kernel_outputs(p, x, u, y) and kernel_advance(p, x, u, t, h) over flat float64
 * vectors.  This file only maps FMI calls onto them; "model.h" (generated per block) holds
 * the sizes, the baked parameter vector p, the initial state x0, the input start values and
 * the value reference layout:
 *
 *   vr 0                         time (independent)
 *   vr 1 .. N_PAR                the block's parameters (local constants, baked at export)
 *   vr VR_INPUT + k, k < N_U     input k        -> u[k]
 *   vr VR_OUTPUT + k, k < N_Y    output k       -> y[k]
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "model.h"

typedef struct {
    double time;
    double x[N_X > 0 ? N_X : 1];
    double u[N_U > 0 ? N_U : 1];
} Snapshot;

typedef struct {
    Snapshot now;
    double p[N_P > 0 ? N_P : 1];
    double y[N_Y > 0 ? N_Y : 1];
    int outputs_valid;
    int logging_on;
    int terminated;
    char *name;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log_message;
} Instance;

static void logf_(Instance *m, fmi3Status status, const char *category, const char *fmt, ...) {
    char text[512];
    va_list args;
    if (!m->log_message || (!m->logging_on && status == fmi3OK)) return;
    va_start(args, fmt);
    vsnprintf(text, sizeof text, fmt, args);
    va_end(args);
    m->log_message(m->environment, status, category, text);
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
        logf_(m, fmi3Error, "logStatusError", "the outputs kernel of %s failed", MODEL_NAME);
        return 0;
    }
    m->outputs_valid = 1;
    return 1;
}

/* -- inquire, create, destroy ---------------------------------------------------------- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    (void)nCategories;
    (void)categories;
    ((Instance *)instance)->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *m;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, INSTANTIATION_TOKEN) != 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "instantiation token does not match this FMU's modelDescription.xml");
        return NULL;
    }
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "this FMU has no events: eventModeUsed must be false");
        return NULL;
    }
    m = calloc(1, sizeof(Instance));
    if (!m) return NULL;
    m->name = strdup(instanceName ? instanceName : MODEL_NAME);
    m->logging_on = loggingOn;
    m->environment = instanceEnvironment;
    m->log_message = logMessage;
    reset_instance(m);
    return m;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this FMU is co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    return fmi3InstantiateModelExchange(instanceName, instantiationToken, resourcePath, visible,
                                        loggingOn, instanceEnvironment, logMessage);
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *m = instance;
    if (!m) return;
    free(m->name);
    free(m);
}

/* -- life cycle ------------------------------------------------------------------------ */
fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    ((Instance *)instance)->now.time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    (void)instance;
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    (void)instance;
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    ((Instance *)instance)->terminated = 1;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    reset_instance(instance);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *m = instance;
    int k;
    (void)noSetFMUStatePriorToCurrentPoint;
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = m->now.time;
    if (m->terminated) {
        logf_(m, fmi3Error, "logStatusError", "doStep after terminate");
        return fmi3Error;
    }
    if (!(communicationStepSize > 0)) {
        logf_(m, fmi3Error, "logStatusError", "communicationStepSize %g must be > 0",
              communicationStepSize);
        return fmi3Error;
    }
    kernel_failed = 0;
    kernel_advance(m->p, m->now.x, m->now.u, currentCommunicationPoint, communicationStepSize);
    m->outputs_valid = 0;
    for (k = 0; k < N_X; k++) kernel_failed |= !isfinite(m->now.x[k]);
    if (kernel_failed) {
        /* the state is not trusted any more: the host must stop (or roll back) */
        logf_(m, fmi3Error, "logStatusError", "%s: the step from t = %g s by %g s failed "
              "(non-finite state or a failing kernel)", m->name, currentCommunicationPoint,
              communicationStepSize);
        *terminateSimulation = fmi3True;
        return fmi3Error;
    }
    m->now.time = currentCommunicationPoint + communicationStepSize;
    *lastSuccessfulTime = m->now.time;
    logf_(m, fmi3OK, "logEvents", "step to t = %.17g s", m->now.time);
    return fmi3OK;
}

/* -- values ---------------------------------------------------------------------------- */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues) {
    Instance *m = instance;
    size_t i;
    if (nValues < nValueReferences) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (vr == 0) values[i] = m->now.time;
        else if (vr <= N_PAR) values[i] = PARAMETER_VALUES[vr - 1];
        else if (vr >= VR_INPUT && vr < VR_INPUT + N_U) values[i] = m->now.u[vr - VR_INPUT];
        else if (vr >= VR_OUTPUT && vr < VR_OUTPUT + N_Y) {
            if (!refresh_outputs(m)) return fmi3Error;
            values[i] = m->y[vr - VR_OUTPUT];
        } else {
            logf_(m, fmi3Error, "logStatusError", "unknown value reference %u", vr);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues) {
    Instance *m = instance;
    size_t i;
    if (nValues < nValueReferences) return fmi3Error;
    for (i = 0; i < nValueReferences; i++) {
        fmi3ValueReference vr = valueReferences[i];
        if (vr >= VR_INPUT && vr < VR_INPUT + N_U) {
            m->now.u[vr - VR_INPUT] = values[i];
            m->outputs_valid = 0;
        } else {
            logf_(m, fmi3Error, "logStatusError",
                  "value reference %u is not an input (parameters are baked at export)", vr);
            return fmi3Error;
        }
    }
    return fmi3OK;
}

/* -- FMU state: the state vector, the inputs and the time ------------------------------- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Snapshot *s = *FMUState ? *FMUState : malloc(sizeof(Snapshot));
    if (!s) return fmi3Error;
    *s = ((Instance *)instance)->now;
    *FMUState = s;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance *m = instance;
    if (!FMUState) return fmi3Error;
    m->now = *(Snapshot *)FMUState;
    m->outputs_valid = 0;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    free(*FMUState);
    *FMUState = NULL;
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState,
                                      size_t *size) {
    (void)instance;
    (void)FMUState;
    *size = sizeof(Snapshot);
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState,
                                 fmi3Byte serializedState[], size_t size) {
    (void)instance;
    if (size < sizeof(Snapshot)) return fmi3Error;
    memcpy(serializedState, FMUState, sizeof(Snapshot));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *FMUState) {
    Snapshot *s;
    (void)instance;
    if (size != sizeof(Snapshot)) return fmi3Error;
    s = malloc(sizeof(Snapshot));
    if (!s) return fmi3Error;
    memcpy(s, serializedState, sizeof(Snapshot));
    *FMUState = s;
    return fmi3OK;
}

/* -- what this FMU does not have: every other function of the FMI 3.0 API -------------- */
static fmi3Status unsupported(fmi3Instance instance, const char *function) {
    if (instance)
        logf_(instance, fmi3Error, "logStatusError", "%s is not supported by %s", function,
              MODEL_NAME);
    return fmi3Error;
}

#include "unsupported.h"
