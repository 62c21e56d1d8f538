/* FMI 2.0 co-simulation API shared by the turtle-cosim FMUs (see fmu_framework.h). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_framework.h"

#define SNAPSHOT_MAGIC 0x54435331u /* "TCS1" */

/* An FMU state: everything that evolves, so restoring it continues a run bit for bit. */
typedef struct {
    unsigned int magic;
    unsigned int size; /* sizeof(Snapshot), guards against states from another build or model */
    char guid[40];
    FmuState state;
    double time;
    int dirty;
    ModelData data;
} Snapshot;

/* ---------------------------------------------------------------------------------------------- */
/* Logging */

static void log_message(ModelInstance *comp, fmi2Status status, const char *category, const char *fmt,
                        va_list args) {
    char buf[1024], esc[2048];
    size_t i, j;
    if (!comp || !comp->callbacks.logger) return;
    vsnprintf(buf, sizeof(buf), fmt, args);
    /* The FMI logger is printf-like: a '%' in the text (a name, a GUID) must reach it as "%%". */
    for (i = j = 0; buf[i] && j + 2 < sizeof(esc); i++) {
        if (buf[i] == '%') esc[j++] = '%';
        esc[j++] = buf[i];
    }
    esc[j] = '\0';
    comp->callbacks.logger(comp->callbacks.componentEnvironment, comp->instanceName, status, category, esc);
}

void fmu_log_error(ModelInstance *comp, const char *fmt, ...) {
    va_list args; /* errors are always reported, whatever fmi2SetDebugLogging says */
    va_start(args, fmt);
    log_message(comp, fmi2Error, "logStatusError", fmt, args);
    va_end(args);
}

void fmu_log_warning(ModelInstance *comp, const char *fmt, ...) {
    va_list args;
    va_start(args, fmt);
    log_message(comp, fmi2Warning, "logStatusWarning", fmt, args);
    va_end(args);
}

static void log_call(ModelInstance *comp, const char *fmt, ...) {
    va_list args;
    if (!comp->loggingOn) return;
    va_start(args, fmt);
    log_message(comp, fmi2OK, "logEvents", fmt, args);
    va_end(args);
}

static const char *state_name(FmuState s) {
    switch (s) {
    case STATE_INSTANTIATED: return "Instantiated";
    case STATE_INITIALIZATION: return "InitializationMode";
    case STATE_STEP_COMPLETE: return "StepComplete";
    case STATE_TERMINATED: return "Terminated";
    default: return "Error";
    }
}

/* Returns 1 if the call is allowed in the current state, else logs and returns 0. */
static int allowed(ModelInstance *comp, const char *call, unsigned int mask) {
    if (!comp) return 0;
    if (mask & (1u << comp->state)) return 1;
    if (comp->state == STATE_ERROR)
        fmu_log_error(comp, "%s: the instance is in the error state after an earlier error; call fmi2Reset", call);
    else
        fmu_log_error(comp, "%s: not allowed in state %s", call, state_name(comp->state));
    return 0;
}

#define M_INST (1u << STATE_INSTANTIATED)
#define M_INIT (1u << STATE_INITIALIZATION)
#define M_STEP (1u << STATE_STEP_COMPLETE)
#define M_TERM (1u << STATE_TERMINATED)
#define M_ERR (1u << STATE_ERROR)
#define M_ANY (M_INST | M_INIT | M_STEP | M_TERM | M_ERR)

static void *fmu_alloc(ModelInstance *comp, size_t n) {
    if (comp && comp->callbacks.allocateMemory) return comp->callbacks.allocateMemory(1, n);
    return calloc(1, n);
}

static void fmu_free(ModelInstance *comp, void *p) {
    if (!p) return;
    if (comp && comp->callbacks.freeMemory) comp->callbacks.freeMemory(p);
    else free(p);
}

/* Finite inputs and parameters can still drive a model past the range of a double (a torque of
 * 1e308, a huge start position): such a step or initialization is refused, with the variable named,
 * rather than handing out inf/NaN as fmi2OK values. 1 = every Real variable finite. */
static int all_finite(ModelInstance *comp, const char *call) {
    size_t k;
    for (k = 0; k < MODEL_N_VARIABLES; k++) {
        const VarInfo *v = &MODEL_VARIABLES[k];
        double x;
        if (v->type != VAR_REAL) continue;
        x = *(const double *)((const char *)&comp->data + v->offset);
        if (!isfinite(x)) {
            fmu_log_error(comp, "%s: %s = %g at t = %.9g: the inputs or parameters drove the model out of "
                          "range", call, v->name, x, comp->time);
            return 0;
        }
    }
    return 1;
}

static void update_outputs(ModelInstance *comp) {
    if (!comp->dirty) return;
    /* Before the first step the state still follows the (possibly changed) initial parameters. */
    if (comp->state == STATE_INSTANTIATED || comp->state == STATE_INITIALIZATION) model_initialize(&comp->data);
    model_calculate_values(&comp->data);
    comp->dirty = 0;
}

/* ---------------------------------------------------------------------------------------------- */
/* Inquiry, instantiation, logging */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)nCategories;
    (void)categories;
    if (!allowed(comp, "fmi2SetDebugLogging", M_ANY)) return fmi2Error;
    comp->loggingOn = loggingOn ? 1 : 0;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    ModelInstance tmp, *comp;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof(tmp));
    if (functions) tmp.callbacks = *functions;
    tmp.instanceName = (char *)(instanceName ? instanceName : "?");
    if (!instanceName || !instanceName[0]) {
        fmu_log_error(&tmp, "fmi2Instantiate: missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        fmu_log_error(&tmp, "fmi2Instantiate: " MODEL_IDENTIFIER " supports co-simulation only");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        fmu_log_error(&tmp, "fmi2Instantiate: GUID '%s' does not match this binary's '%s'",
                      fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    comp = (ModelInstance *)fmu_alloc(&tmp, sizeof(ModelInstance));
    if (!comp) {
        fmu_log_error(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    comp->callbacks = tmp.callbacks;
    comp->instanceName = (char *)fmu_alloc(&tmp, strlen(instanceName) + 1);
    if (!comp->instanceName) {
        fmu_free(&tmp, comp);
        fmu_log_error(&tmp, "fmi2Instantiate: out of memory");
        return NULL;
    }
    strcpy(comp->instanceName, instanceName);
    comp->loggingOn = loggingOn ? 1 : 0;
    comp->state = STATE_INSTANTIATED;
    comp->time = 0.0;
    comp->dirty = 1;
    model_set_defaults(&comp->data);
    return comp;
}

void fmi2FreeInstance(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    fmi2CallbackFunctions cb;
    if (!comp) return;
    cb = comp->callbacks;
    {
        ModelInstance tmp; /* free with the callbacks, after the instance itself is gone */
        memset(&tmp, 0, sizeof(tmp));
        tmp.callbacks = cb;
        fmu_free(&tmp, comp->instanceName);
        fmu_free(&tmp, comp);
    }
}

/* ---------------------------------------------------------------------------------------------- */
/* Initialization, termination, reset */

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!allowed(comp, "fmi2SetupExperiment", M_INST)) return fmi2Error;
    if (!isfinite(startTime)) {
        fmu_log_error(comp, "fmi2SetupExperiment: startTime = %g is not finite", startTime);
        return fmi2Error;
    }
    comp->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2EnterInitializationMode", M_INST)) return fmi2Error;
    comp->state = STATE_INITIALIZATION;
    comp->dirty = 1;
    log_call(comp, "fmi2EnterInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2ExitInitializationMode", M_INIT)) return fmi2Error;
    if (model_check_parameters(comp) != 0) {
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    model_initialize(&comp->data);
    model_calculate_values(&comp->data);
    comp->dirty = 0;
    if (!all_finite(comp, "fmi2ExitInitializationMode")) {
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    comp->state = STATE_STEP_COMPLETE;
    log_call(comp, "fmi2ExitInitializationMode");
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2Terminate", M_STEP | M_INIT)) return fmi2Error;
    comp->state = STATE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2Reset", M_ANY)) return fmi2Error;
    comp->state = STATE_INSTANTIATED;
    comp->time = 0.0;
    comp->dirty = 1;
    model_set_defaults(&comp->data);
    return fmi2OK;
}

/* ---------------------------------------------------------------------------------------------- */
/* Getting and setting variables */

static const VarInfo *lookup(ModelInstance *comp, const char *call, fmi2ValueReference vr, VarType type) {
    const VarInfo *v;
    if (vr >= MODEL_N_VARIABLES) {
        fmu_log_error(comp, "%s: unknown value reference %u", call, vr);
        return NULL;
    }
    v = &MODEL_VARIABLES[vr];
    if (v->type != type) {
        fmu_log_error(comp, "%s: variable %s (value reference %u) has another type", call, v->name, vr);
        return NULL;
    }
    return v;
}

/* Checks that value may be written to v now; logs and returns 0 if not. */
static int check_set(ModelInstance *comp, const char *call, const VarInfo *v, double value) {
    if (v->kind == VAR_OUTPUT) {
        fmu_log_error(comp, "%s: %s is an output and cannot be set", call, v->name);
        return 0;
    }
    if (v->kind == VAR_PARAMETER && !(comp->state == STATE_INSTANTIATED || comp->state == STATE_INITIALIZATION)) {
        fmu_log_error(comp, "%s: %s is a fixed parameter; it can only be set before initialization ends",
                      call, v->name);
        return 0;
    }
    if (!isfinite(value)) {
        fmu_log_error(comp, "%s: %s = %g is not a finite number", call, v->name, value);
        return 0;
    }
    if (v->min_exclusive ? !(value > v->min) : !(value >= v->min)) {
        fmu_log_error(comp, "%s: %s = %g is out of range: it must be %s %g", call, v->name, value,
                      v->min_exclusive ? ">" : ">=", v->min);
        return 0;
    }
    if (v->has_max && !(value <= v->max)) {
        fmu_log_error(comp, "%s: %s = %g is out of range: it must be <= %g", call, v->name, value, v->max);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    if (!allowed(comp, "fmi2GetReal", M_ANY)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        fmu_log_error(comp, "fmi2GetReal: null array argument");
        return fmi2Error;
    }
    update_outputs(comp);
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2GetReal", vr[k], VAR_REAL);
        if (!v) return fmi2Error;
        value[k] = *(const double *)((const char *)&comp->data + v->offset);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    if (!allowed(comp, "fmi2SetReal", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        fmu_log_error(comp, "fmi2SetReal: null array argument");
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) { /* all or nothing: check every value before writing any */
        const VarInfo *v = lookup(comp, "fmi2SetReal", vr[k], VAR_REAL);
        if (!v || !check_set(comp, "fmi2SetReal", v, value[k])) return fmi2Error;
    }
    for (k = 0; k < nvr; k++)
        *(double *)((char *)&comp->data + MODEL_VARIABLES[vr[k]].offset) = value[k];
    comp->dirty = 1;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    if (!allowed(comp, "fmi2GetInteger", M_ANY)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        fmu_log_error(comp, "fmi2GetInteger: null array argument");
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2GetInteger", vr[k], VAR_INTEGER);
        if (!v) return fmi2Error;
        value[k] = *(const int *)((const char *)&comp->data + v->offset);
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    size_t k;
    if (!allowed(comp, "fmi2SetInteger", M_INST | M_INIT | M_STEP)) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) {
        fmu_log_error(comp, "fmi2SetInteger: null array argument");
        return fmi2Error;
    }
    for (k = 0; k < nvr; k++) {
        const VarInfo *v = lookup(comp, "fmi2SetInteger", vr[k], VAR_INTEGER);
        if (!v || !check_set(comp, "fmi2SetInteger", v, (double)value[k])) return fmi2Error;
    }
    for (k = 0; k < nvr; k++)
        *(int *)((char *)&comp->data + MODEL_VARIABLES[vr[k]].offset) = value[k];
    comp->dirty = 1;
    return fmi2OK;
}

/* These models have no Boolean or String variables: any value reference is unknown. */
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2GetBoolean", M_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmu_log_error(comp, "fmi2GetBoolean: unknown value reference %u", vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2SetBoolean", M_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmu_log_error(comp, "fmi2SetBoolean: unknown value reference %u", vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2GetString", M_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmu_log_error(comp, "fmi2GetString: unknown value reference %u", vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2SetString", M_ANY)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    fmu_log_error(comp, "fmi2SetString: unknown value reference %u", vr ? vr[0] : 0u);
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------------- */
/* FMU state */

static void take_snapshot(const ModelInstance *comp, Snapshot *s) {
    memset(s, 0, sizeof(*s));
    s->magic = SNAPSHOT_MAGIC;
    s->size = (unsigned int)sizeof(Snapshot);
    strncpy(s->guid, MODEL_GUID, sizeof(s->guid) - 1);
    s->state = comp->state;
    s->time = comp->time;
    s->dirty = comp->dirty;
    s->data = comp->data;
}

static int snapshot_valid(ModelInstance *comp, const char *call, const Snapshot *s) {
    if (s->magic != SNAPSHOT_MAGIC || s->size != sizeof(Snapshot) || strncmp(s->guid, MODEL_GUID, sizeof(s->guid)) != 0) {
        fmu_log_error(comp, "%s: the FMU state does not come from this model (" MODEL_IDENTIFIER ")", call);
        return 0;
    }
    if ((unsigned int)s->state > (unsigned int)STATE_ERROR || !isfinite(s->time)) {
        fmu_log_error(comp, "%s: the FMU state is corrupt (state %d, time %g)", call, (int)s->state, s->time);
        return 0;
    }
    return 1;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    Snapshot *s;
    if (!allowed(comp, "fmi2GetFMUstate", M_INST | M_INIT | M_STEP | M_TERM)) return fmi2Error;
    if (!FMUstate) {
        fmu_log_error(comp, "fmi2GetFMUstate: null FMUstate pointer");
        return fmi2Error;
    }
    s = (Snapshot *)*FMUstate; /* FMI 2.0: a non-null state is overwritten in place */
    if (!s) {
        s = (Snapshot *)fmu_alloc(comp, sizeof(Snapshot));
        if (!s) {
            fmu_log_error(comp, "fmi2GetFMUstate: out of memory");
            return fmi2Error;
        }
    }
    take_snapshot(comp, s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    const Snapshot *s = (const Snapshot *)FMUstate;
    if (!allowed(comp, "fmi2SetFMUstate", M_INST | M_INIT | M_STEP | M_TERM | M_ERR)) return fmi2Error;
    if (!s) {
        fmu_log_error(comp, "fmi2SetFMUstate: null FMUstate");
        return fmi2Error;
    }
    if (!snapshot_valid(comp, "fmi2SetFMUstate", s)) return fmi2Error;
    comp->state = s->state;
    comp->time = s->time;
    comp->dirty = s->dirty;
    comp->data = s->data;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2FreeFMUstate", M_ANY)) return fmi2Error;
    if (FMUstate && *FMUstate) {
        fmu_free(comp, *FMUstate);
        *FMUstate = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2SerializedFMUstateSize", M_ANY)) return fmi2Error;
    if (!FMUstate || !size) {
        fmu_log_error(comp, "fmi2SerializedFMUstateSize: null argument");
        return fmi2Error;
    }
    *size = sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2SerializeFMUstate", M_ANY)) return fmi2Error;
    if (!FMUstate || !serializedState) {
        fmu_log_error(comp, "fmi2SerializeFMUstate: null argument");
        return fmi2Error;
    }
    if (size < sizeof(Snapshot)) {
        fmu_log_error(comp, "fmi2SerializeFMUstate: buffer of %lu bytes is smaller than the %lu the state needs",
                      (unsigned long)size, (unsigned long)sizeof(Snapshot));
        return fmi2Error;
    }
    memcpy(serializedState, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    ModelInstance *comp = (ModelInstance *)c;
    Snapshot tmp, *s;
    if (!allowed(comp, "fmi2DeSerializeFMUstate", M_ANY)) return fmi2Error;
    if (!serializedState || !FMUstate) {
        fmu_log_error(comp, "fmi2DeSerializeFMUstate: null argument");
        return fmi2Error;
    }
    if (size != sizeof(Snapshot)) {
        fmu_log_error(comp, "fmi2DeSerializeFMUstate: %lu bytes given, a state of " MODEL_IDENTIFIER
                      " has %lu", (unsigned long)size, (unsigned long)sizeof(Snapshot));
        return fmi2Error;
    }
    memcpy(&tmp, serializedState, sizeof(Snapshot));
    if (!snapshot_valid(comp, "fmi2DeSerializeFMUstate", &tmp)) return fmi2Error;
    s = (Snapshot *)*FMUstate;
    if (!s) {
        s = (Snapshot *)fmu_alloc(comp, sizeof(Snapshot));
        if (!s) {
            fmu_log_error(comp, "fmi2DeSerializeFMUstate: out of memory");
            return fmi2Error;
        }
    }
    *s = tmp;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (comp) fmu_log_error(comp, "fmi2GetDirectionalDerivative: not supported (providesDirectionalDerivative=false)");
    return fmi2Error;
}

/* ---------------------------------------------------------------------------------------------- */
/* Co-simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (comp) fmu_log_error(comp, "fmi2SetRealInputDerivatives: not supported (canInterpolateInputs=false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)vr; (void)nvr; (void)order; (void)value;
    if (comp) fmu_log_error(comp, "fmi2GetRealOutputDerivatives: not supported (maxOutputDerivativeOrder=0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ModelInstance *comp = (ModelInstance *)c;
    double tol;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!allowed(comp, "fmi2DoStep", M_STEP)) return fmi2Error;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize)) {
        fmu_log_error(comp, "fmi2DoStep: communicationStepSize = %g must be a finite number > 0", communicationStepSize);
        return fmi2Error;
    }
    /* The master keeps integer time; a mismatch beyond rounding means a skipped or repeated step. */
    tol = 1e-9 + 1e-12 * fabs(comp->time);
    if (!isfinite(currentCommunicationPoint) || fabs(currentCommunicationPoint - comp->time) > tol) {
        fmu_log_error(comp, "fmi2DoStep: currentCommunicationPoint = %.17g but the instance is at t = %.17g",
                      currentCommunicationPoint, comp->time);
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    if (model_do_step(comp, communicationStepSize) != 0) {
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    comp->time = currentCommunicationPoint + communicationStepSize;
    comp->dirty = 1;
    update_outputs(comp);
    if (!all_finite(comp, "fmi2DoStep")) {
        comp->state = STATE_ERROR;
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ModelInstance *comp = (ModelInstance *)c;
    if (comp) fmu_log_error(comp, "fmi2CancelStep: not supported (steps are never asynchronous)");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2GetStatus", M_ANY)) return fmi2Error;
    if (s == fmi2DoStepStatus && value) {
        *value = comp->state == STATE_ERROR ? fmi2Error : fmi2OK;
        return fmi2OK;
    }
    fmu_log_error(comp, "fmi2GetStatus: status kind %d not available", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2GetRealStatus", M_ANY)) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = comp->time;
        return fmi2OK;
    }
    fmu_log_error(comp, "fmi2GetRealStatus: status kind %d not available", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2GetIntegerStatus", M_ANY)) return fmi2Error;
    fmu_log_error(comp, "fmi2GetIntegerStatus: status kind %d not available", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    ModelInstance *comp = (ModelInstance *)c;
    if (!allowed(comp, "fmi2GetBooleanStatus", M_ANY)) return fmi2Error;
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    fmu_log_error(comp, "fmi2GetBooleanStatus: status kind %d not available", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    ModelInstance *comp = (ModelInstance *)c;
    (void)value;
    if (!allowed(comp, "fmi2GetStringStatus", M_ANY)) return fmi2Error;
    fmu_log_error(comp, "fmi2GetStringStatus: status kind %d not available", (int)s);
    return fmi2Discard;
}
