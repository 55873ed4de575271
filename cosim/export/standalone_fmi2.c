/* FMI 2.0 co-simulation layer of a standalone cosim FMU: FMI calls onto the core
 * (standalone_core.h), which runs the block's compiled kernels. */
#include "fmi2Functions.h"
#include "standalone_core.h"

static void log2_(Instance *m, int status, const char *category, const char *text) {
    const fmi2CallbackFunctions *callbacks = m->host;
    callbacks->logger(callbacks->componentEnvironment, m->name, (fmi2Status)status, category,
                      "%s", text);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    ((Instance *)c)->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *m;
    const char *why = NULL;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL; /* the standard requires a logger */
    if (fmuType != fmi2CoSimulation) why = "this FMU is co-simulation only";
    else if (!fmuGUID || strcmp(fmuGUID, INSTANTIATION_TOKEN) != 0)
        why = "GUID does not match this FMU's modelDescription.xml";
    if (why) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error,
                          "logStatusError", "%s", why);
        return NULL;
    }
    m = new_instance(instanceName, loggingOn, log2_, functions, NULL);
    if (m) reset_instance(m);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free_instance(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    ((Instance *)c)->now.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    (void)c;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Instance *)c)->terminated = 1;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    reset_instance(c);
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)step(c, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return (fmi2Status)get_reals(c, vr, nvr, value);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return (fmi2Status)set_reals(c, vr, nvr, value);
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    return (fmi2Status)get_state(c, FMUstate);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    return (fmi2Status)set_state(c, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    return (fmi2Status)free_state(FMUstate);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    (void)FMUstate;
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte bytes[],
                                 size_t size) {
    (void)c;
    return (fmi2Status)serialize_state(FMUstate, (unsigned char *)bytes, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    (void)c;
    return (fmi2Status)deserialize_state((const unsigned char *)serializedState, size, FMUstate);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c;
    (void)s;
    *value = fmi2OK; /* doStep never returns fmi2Pending */
    return fmi2OK;
}

/* every other function of the FMI 2.0 API: not supported (fmi2Error, logged) */
static fmi2Status unsupported(fmi2Component c, const char *function) {
    if (c)
        log_message(c, STATUS_ERROR, "logStatusError", "%s is not supported by %s", function,
                    MODEL_NAME);
    return fmi2Error;
}

#include "unsupported.h"
