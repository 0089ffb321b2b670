/* The FMI 2.0 Co-Simulation frame shared by every plant and controller FMU.
 *
 * A model (model.h) supplies start values, initialization, doStep and outputs; this file owns
 * the rest of the standard: the state machine of the Co-Simulation interface (FMI 2.0 Sec. 4.2.4,
 * each function allowed in a set of states), value references, input derivatives, FMU state as
 * a plain copy of FmuState, its checked serialization, and logging. The validation of parameter
 * values and the messages are variables.c's, shared with the plant's mechanics library.
 * No global mutable state: an instance owns everything it uses. */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2Functions.h"
#include "variables.h"

typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_STEP_COMPLETE = 1 << 2,
    S_STEP_FAILED = 1 << 3,
    S_TERMINATED = 1 << 4,
    S_ERROR = 1 << 5,
    S_FATAL = 1 << 6
} FrameState;

#define S_ANY_BUT_FATAL (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)
#define S_INITIALIZED (S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)

typedef struct {
    char name[128];
    fmi2CallbackFunctions cb;
    int logging_on;
    int log_calls;
    FrameState state;
    double stop_time;
    int stop_time_defined;
    FmuState s;
    ModelWork work;          /* the model's, beside its state: not saved with it */
} Instance;

/* ---------------------------------------------------------------- logging (messages: variables.c) */

static void log_status(Instance *in, fmi2Status status, const char *category, const char *fmt, ...) {
    if (!in || !in->cb.logger) return;
    if (status == fmi2OK && !(in->logging_on && in->log_calls)) return;
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the logger takes a format string: a literal percent must not be read as one */
    for (char *p = buf; *p; p++) if (*p == '%') *p = '#';
    in->cb.logger(in->cb.componentEnvironment, in->name, status, category, buf);
}

static fmi2Status fail(Instance *in, const char *fn, const char *fmt, ...) {
    char buf[768];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    log_status(in, fmi2Error, "logStatusError", "%s: %s", fn, buf);
    in->state = S_ERROR;
    return fmi2Error;
}

static const char *state_name(FrameState st) {
    switch (st) {
    case S_INSTANTIATED: return "Instantiated";
    case S_INIT: return "InitializationMode";
    case S_STEP_COMPLETE: return "StepComplete";
    case S_STEP_FAILED: return "StepFailed";
    case S_TERMINATED: return "Terminated";
    case S_ERROR: return "Error";
    default: return "Fatal";
    }
}

/* Every function starts here: a NULL instance or a call in a state that does not allow it is an
 * error with a sentence, never a crash. */
static int allowed(Instance *in, const char *fn, int states) {
    if (!in) return 0;
    if (!(in->state & states)) {
        log_status(in, fmi2Error, "logStatusError", "%s must not be called in state %s", fn, state_name(in->state));
        if (in->state != S_FATAL) in->state = S_ERROR;
        return 0;
    }
    log_status(in, fmi2OK, "logCalls", "%s", fn);
    return 1;
}

#define ENTER(fn, states)                              \
    Instance *in = (Instance *)c;                      \
    if (!allowed(in, fn, states)) return fmi2Error;

/* ---------------------------------------------------------------- inputs */

void frame_inputs_at(const FmuState *s, double t, double *u) {
    for (int i = 0; i < NU; i++) {
        double dt = t - s->t_input[i], p = 1.0, val = s->r[IDX_INPUT[i]];
        for (int k = 0; k < MAX_INPUT_ORDER; k++) {
            p *= dt / (k + 1);
            val += s->du[i][k] * p;
        }
        u[i] = val;
    }
}

static int input_slot(int idx) {
    for (int i = 0; i < NU; i++) if (IDX_INPUT[i] == idx) return i;
    return -1;
}

/* ---------------------------------------------------------------- variables */

static const VarInfo *lookup(Instance *in, const char *fn, fmi2ValueReference vr, int type) {
    static const char *const type_names[] = {"Real", "Integer", "Boolean"};
    if (vr >= NVARS) {
        fail(in, fn, "value reference %u does not exist (valid: 0 to %d)", vr, NVARS - 1);
        return NULL;
    }
    const VarInfo *v = &MODEL_VARS[vr];
    if (v->type != type) {
        fail(in, fn, "variable '%s' (value reference %u) is %s, not %s", v->name, vr, type_names[v->type], type_names[type]);
        return NULL;
    }
    return v;
}

static int settable(Instance *in, const char *fn, const VarInfo *v) {
    if (v->causality == C_INPUT) return 1;
    if (v->causality == C_PARAMETER) {
        if (in->state & (S_INSTANTIATED | S_INIT)) return 1;
        if (v->variability == V_TUNABLE && in->state == S_STEP_COMPLETE) return 1;
        fail(in, fn, "parameter '%s' is fixed: it can be set only before fmi2ExitInitializationMode", v->name);
        return 0;
    }
    fail(in, fn, "variable '%s' is an output: it cannot be set", v->name);
    return 0;
}

/* Outputs are computed when read. In Initialization Mode they follow from the start values as
 * they are now, computed on a scratch copy that the exit of Initialization Mode recomputes. */
static int refresh_outputs(Instance *in, const char *fn) {
    if (!(in->state & (S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED)) || in->s.outputs_valid) return 1;
    if (in->state == S_INIT) {
        Message err = {{0}};
        FmuState *scratch = in->cb.allocateMemory ? in->cb.allocateMemory(1, sizeof *scratch) : calloc(1, sizeof *scratch);
        if (!scratch) { fail(in, fn, "out of memory"); return 0; }
        *scratch = in->s;
        int ok = validate_ranges(&in->s, &err) && model_initialize(scratch, &err);
        if (ok) {
            model_outputs(scratch);
            memcpy(in->s.r, scratch->r, sizeof in->s.r);
            memcpy(in->s.z, scratch->z, sizeof in->s.z);
            memcpy(in->s.b, scratch->b, sizeof in->s.b);
        }
        if (in->cb.freeMemory) in->cb.freeMemory(scratch); else free(scratch);
        if (!ok) { fail(in, fn, "outputs in Initialization Mode: %s", err.text); return 0; }
    } else {
        model_outputs(&in->s);
    }
    in->s.outputs_valid = 1;
    return 1;
}

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories, const fmi2String categories[]) {
    ENTER("fmi2SetDebugLogging", S_ANY_BUT_FATAL)
    in->logging_on = loggingOn;
    in->log_calls = nCategories == 0;
    for (size_t i = 0; i < nCategories; i++) {
        if (!categories || !categories[i]) continue;
        if (!strcmp(categories[i], "logCalls")) in->log_calls = 1;
        else if (strcmp(categories[i], "logStatusError"))
            log_status(in, fmi2Warning, "logStatusWarning", "fmi2SetDebugLogging: unknown category '%s' (known: logStatusError, logCalls)", categories[i]);
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID, fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible, fmi2Boolean loggingOn) {
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return NULL;
    if (!functions->allocateMemory != !functions->freeMemory) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: allocateMemory and freeMemory must be given together");
        return NULL;
    }
    Instance tmp;
    memset(&tmp, 0, sizeof tmp);
    tmp.cb = *functions;
    snprintf(tmp.name, sizeof tmp.name, "%s", instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        log_status(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: the instance name must not be empty");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        log_status(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: this FMU implements Co-Simulation only, not Model Exchange");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID_STR)) {
        log_status(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: GUID '%s' does not match this FMU's '%s' (modelDescription.xml from another build?)",
                   fmuGUID ? fmuGUID : "(null)", MODEL_GUID_STR);
        return NULL;
    }
    Instance *in = functions->allocateMemory ? functions->allocateMemory(1, sizeof(Instance)) : calloc(1, sizeof(Instance));
    if (!in) {
        log_status(&tmp, fmi2Error, "logStatusError", "fmi2Instantiate: out of memory");
        return NULL;
    }
    memcpy(in, &tmp, sizeof tmp);
    in->logging_on = loggingOn;
    in->state = S_INSTANTIATED;
    in->s.stop_time = INFINITY;
    model_start_values(&in->s);
    return in;
}

void fmi2FreeInstance(fmi2Component c) {
    Instance *in = (Instance *)c;
    if (!in) return;
    if (in->cb.freeMemory) in->cb.freeMemory(in);
    else free(in);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    ENTER("fmi2SetupExperiment", S_INSTANTIATED)
    if (!isfinite(startTime)) return fail(in, "fmi2SetupExperiment", "startTime = %g must be finite", startTime);
    if (toleranceDefined && !(tolerance > 0.0 && tolerance < 1.0))
        return fail(in, "fmi2SetupExperiment", "tolerance = %g must be in (0, 1)", tolerance);
#ifdef R_RTOL
    if (toleranceDefined) in->s.r[R_RTOL] = tolerance;
#endif
    in->s.time = startTime;
    for (int i = 0; i < NU; i++) in->s.t_input[i] = startTime;
    in->stop_time_defined = stopTimeDefined;
    in->stop_time = stopTime;
    in->s.stop_time = stopTimeDefined ? stopTime : INFINITY;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ENTER("fmi2EnterInitializationMode", S_INSTANTIATED)
    in->state = S_INIT;
    in->s.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    ENTER("fmi2ExitInitializationMode", S_INIT)
    Message err = {{0}};
    if (!validate_ranges(&in->s, &err) || !model_initialize(&in->s, &err))
        return fail(in, "fmi2ExitInitializationMode", "%s", err.text);
    in->s.outputs_valid = 0;
    in->state = S_STEP_COMPLETE;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ENTER("fmi2Terminate", S_STEP_COMPLETE | S_STEP_FAILED)
    in->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    ENTER("fmi2Reset", S_ANY_BUT_FATAL)
    in->state = S_INSTANTIATED;
    memset(&in->s, 0, sizeof in->s);
    memset(&in->work, 0, sizeof in->work);
    in->s.stop_time = INFINITY;
    model_start_values(&in->s);
    return fmi2OK;
}

/* ---------------------------------------------------------------- get and set */

#define GETTER(FN, CTYPE, TYPE, ARRAY, CONVERT)                                                        \
    fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, CTYPE value[]) {           \
        ENTER(#FN, S_INITIALIZED)                                                                       \
        if (nvr > 0 && (!vr || !value)) return fail(in, #FN, "vr and value must not be NULL");         \
        if (!refresh_outputs(in, #FN)) return fmi2Error;                                                \
        for (size_t i = 0; i < nvr; i++) {                                                              \
            const VarInfo *v = lookup(in, #FN, vr[i], TYPE);                                            \
            if (!v) return fmi2Error;                                                                   \
            value[i] = CONVERT(in->s.ARRAY[v->index]);                                                  \
        }                                                                                               \
        return fmi2OK;                                                                                  \
    }

#define AS_IS(x) (x)
#define AS_BOOL(x) ((x) ? fmi2True : fmi2False)
GETTER(fmi2GetReal, fmi2Real, T_REAL, r, AS_IS)
GETTER(fmi2GetInteger, fmi2Integer, T_INTEGER, z, AS_IS)
GETTER(fmi2GetBoolean, fmi2Boolean, T_BOOLEAN, b, AS_BOOL)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    ENTER("fmi2GetString", S_INITIALIZED)
    (void)value;
    if (nvr > 0) return fail(in, "fmi2GetString", "this FMU has no String variables (value reference %u)", vr ? vr[0] : 0);
    return fmi2OK;
}

#define SETTER(FN, CTYPE, TYPE, ARRAY, CHECK)                                                          \
    fmi2Status FN(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const CTYPE value[]) {     \
        ENTER(#FN, S_INSTANTIATED | S_INIT | S_STEP_COMPLETE)                                           \
        if (nvr > 0 && (!vr || !value)) return fail(in, #FN, "vr and value must not be NULL");         \
        for (size_t i = 0; i < nvr; i++) {                                                              \
            const VarInfo *v = lookup(in, #FN, vr[i], TYPE);                                            \
            if (!v || !settable(in, #FN, v)) return fmi2Error;                                          \
            if (v->causality == C_PARAMETER) in->s.param_hash = 0;                                      \
            CHECK                                                                                       \
            in->s.ARRAY[v->index] = value[i];                                                           \
        }                                                                                               \
        in->s.outputs_valid = 0;                                                                        \
        return fmi2OK;                                                                                  \
    }

/* Setting an input's value starts a new polynomial: its derivatives are zero until set again.
 * After initialization an input must be a finite number (parameters are checked at exit of
 * initialization mode, all at once). */
#define CHECK_REAL                                                                                      \
    if (v->causality == C_INPUT) {                                                                      \
        int slot = input_slot(v->index);                                                                \
        if (!isfinite(value[i]) && in->state == S_STEP_COMPLETE)                                        \
            return fail(in, "fmi2SetReal", "input '%s' = %g must be a finite number", v->name, value[i]); \
        if (slot >= 0) {                                                                                \
            for (int k = 0; k < MAX_INPUT_ORDER; k++) in->s.du[slot][k] = 0.0;                          \
            in->s.t_input[slot] = in->s.time;                                                           \
        }                                                                                               \
    }
#define CHECK_NONE
SETTER(fmi2SetReal, fmi2Real, T_REAL, r, CHECK_REAL)
SETTER(fmi2SetInteger, fmi2Integer, T_INTEGER, z, CHECK_NONE)
SETTER(fmi2SetBoolean, fmi2Boolean, T_BOOLEAN, b, CHECK_NONE)

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    ENTER("fmi2SetString", S_INSTANTIATED | S_INIT | S_STEP_COMPLETE)
    (void)value;
    if (nvr > 0) return fail(in, "fmi2SetString", "this FMU has no String variables (value reference %u)", vr ? vr[0] : 0);
    return fmi2OK;
}

/* ---------------------------------------------------------------- FMU state */

#define STATE_MAGIC "cosimFS"
#define STATE_VERSION 6u     /* 2: the kernel's per-contact event masks (the event contract); 3: its pending step; 4: leaner; 5: compliant contacts' onset speeds; 6: an event left due by an early return */

typedef struct {
    char magic[8];
    uint32_t version;
    uint32_t payload_size;
    char guid[64];
    uint64_t checksum;
} StateHeader;

/* detects a corrupted payload */
static uint64_t checksum(const void *data, size_t n) { return fnv1a(FNV_START, data, n); }

typedef struct {
    FrameState state;
    FmuState s;
} SavedState;

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2GetFMUstate", S_ANY_BUT_FATAL)
    if (!FMUstate) return fail(in, "fmi2GetFMUstate", "FMUstate must not be NULL");
    SavedState *st = *FMUstate;
    if (!st) {
        st = in->cb.allocateMemory ? in->cb.allocateMemory(1, sizeof *st) : calloc(1, sizeof *st);
        if (!st) return fail(in, "fmi2GetFMUstate", "out of memory");
    }
    st->state = in->state;
    st->s = in->s;
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    ENTER("fmi2SetFMUstate", S_ANY_BUT_FATAL)
    if (!FMUstate) return fail(in, "fmi2SetFMUstate", "FMUstate must not be NULL");
    const SavedState *st = FMUstate;
    in->state = st->state;
    in->s = st->s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    ENTER("fmi2FreeFMUstate", S_ANY_BUT_FATAL)
    if (!FMUstate || !*FMUstate) return fmi2OK;
    if (in->cb.freeMemory) in->cb.freeMemory(*FMUstate);
    else free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    ENTER("fmi2SerializedFMUstateSize", S_ANY_BUT_FATAL)
    (void)FMUstate;
    if (!size) return fail(in, "fmi2SerializedFMUstateSize", "size must not be NULL");
    *size = sizeof(StateHeader) + sizeof(SavedState);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    ENTER("fmi2SerializeFMUstate", S_ANY_BUT_FATAL)
    if (!FMUstate || !serializedState) return fail(in, "fmi2SerializeFMUstate", "FMUstate and serializedState must not be NULL");
    if (size < sizeof(StateHeader) + sizeof(SavedState))
        return fail(in, "fmi2SerializeFMUstate", "buffer of %zu bytes is too small: %zu needed", size, sizeof(StateHeader) + sizeof(SavedState));
    StateHeader h;
    memset(&h, 0, sizeof h);
    memcpy(h.magic, STATE_MAGIC, sizeof h.magic);
    h.version = STATE_VERSION;
    h.payload_size = (uint32_t)sizeof(SavedState);
    snprintf(h.guid, sizeof h.guid, "%s", MODEL_GUID_STR);
    h.checksum = checksum(FMUstate, sizeof(SavedState));
    memcpy(serializedState, &h, sizeof h);
    memcpy(serializedState + sizeof h, FMUstate, sizeof(SavedState));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size, fmi2FMUstate *FMUstate) {
    ENTER("fmi2DeSerializeFMUstate", S_ANY_BUT_FATAL)
    const char *fn = "fmi2DeSerializeFMUstate";
    if (!serializedState || !FMUstate) return fail(in, fn, "serializedState and FMUstate must not be NULL");
    StateHeader h;
    if (size < sizeof h) return fail(in, fn, "the serialized state has %zu bytes, fewer than its header (%zu)", size, sizeof h);
    memcpy(&h, serializedState, sizeof h);
    if (memcmp(h.magic, STATE_MAGIC, sizeof h.magic))
        return fail(in, fn, "the bytes are not a serialized state of a cosim FMU (bad magic)");
    if (h.version != STATE_VERSION)
        return fail(in, fn, "serialized state version %u is not supported (this FMU reads version %u)", h.version, STATE_VERSION);
    h.guid[sizeof h.guid - 1] = 0;
    if (strcmp(h.guid, MODEL_GUID_STR))
        return fail(in, fn, "the serialized state belongs to another FMU (GUID %s, expected %s)", h.guid, MODEL_GUID_STR);
    if (h.payload_size != sizeof(SavedState) || size != sizeof h + sizeof(SavedState))
        return fail(in, fn, "the serialized state has %zu bytes, expected %zu", size, sizeof h + sizeof(SavedState));
    if (checksum(serializedState + sizeof h, sizeof(SavedState)) != h.checksum)
        return fail(in, fn, "the serialized state is corrupted (checksum mismatch)");
    /* checked in a scratch copy: a refused state leaves the caller's one untouched */
    SavedState tmp;
    memcpy(&tmp, serializedState + sizeof h, sizeof tmp);
    if (!(tmp.state & S_ANY_BUT_FATAL) || (tmp.state & (tmp.state - 1)) || !isfinite(tmp.s.time))
        return fail(in, fn, "the serialized state holds an invalid instance state or time");
    SavedState *st = *FMUstate;
    if (!st) {
        st = in->cb.allocateMemory ? in->cb.allocateMemory(1, sizeof *st) : calloc(1, sizeof *st);
        if (!st) return fail(in, fn, "out of memory");
    }
    *st = tmp;
    *FMUstate = st;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    ENTER("fmi2GetDirectionalDerivative", S_INITIALIZED)
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return fail(in, "fmi2GetDirectionalDerivative", "directional derivatives are not provided (providesDirectionalDerivative=false)");
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], const fmi2Real value[]) {
    ENTER("fmi2SetRealInputDerivatives", S_INSTANTIATED | S_INIT | S_STEP_COMPLETE)
    const char *fn = "fmi2SetRealInputDerivatives";
    if (nvr > 0 && (!vr || !order || !value)) return fail(in, fn, "vr, order and value must not be NULL");
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = lookup(in, fn, vr[i], T_REAL);
        if (!v) return fmi2Error;
        int slot = input_slot(v->index);
        if (v->causality != C_INPUT || slot < 0) return fail(in, fn, "'%s' is not a Real input", v->name);
        if (order[i] < 1 || order[i] > MAX_INPUT_ORDER)
            return fail(in, fn, "derivative order %d of '%s' is not supported (1 to %d)", order[i], v->name, MAX_INPUT_ORDER);
        if (!isfinite(value[i])) return fail(in, fn, "derivative of '%s' = %g must be a finite number", v->name, value[i]);
        /* the polynomial is re-expanded about the current communication point, so that a
         * derivative set here continues it: value and lower derivatives carry over */
        if (in->s.t_input[slot] != in->s.time) {
            double u[ALLOC(NU)], tau = in->s.time - in->s.t_input[slot], d[MAX_INPUT_ORDER];
            frame_inputs_at(&in->s, in->s.time, u);
            for (int k = 0; k < MAX_INPUT_ORDER; k++) {
                double sum = 0.0, p = 1.0;
                for (int j = k; j < MAX_INPUT_ORDER; j++) {
                    sum += in->s.du[slot][j] * p;
                    p *= tau / (j - k + 1);
                }
                d[k] = sum;
            }
            in->s.r[v->index] = u[slot];
            memcpy(in->s.du[slot], d, sizeof d);
            in->s.t_input[slot] = in->s.time;
        }
        in->s.du[slot][order[i] - 1] = value[i];
    }
    in->s.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    ENTER("fmi2GetRealOutputDerivatives", S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED | S_ERROR)
    const char *fn = "fmi2GetRealOutputDerivatives";
    if (nvr > 0 && (!vr || !order || !value)) return fail(in, fn, "vr, order and value must not be NULL");
    for (size_t i = 0; i < nvr; i++) {
        const VarInfo *v = lookup(in, fn, vr[i], T_REAL);
        if (!v) return fmi2Error;
        if (v->causality != C_OUTPUT) return fail(in, fn, "'%s' is not an output", v->name);
        if (order[i] != 1) return fail(in, fn, "derivative order %d of '%s' is not provided (maxOutputDerivativeOrder = 1)", order[i], v->name);
        if (!model_output_derivative(&in->s, v->index, &value[i]))
            return fail(in, fn, "the derivative of '%s' cannot be computed at t = %.17g s", v->name, in->s.time);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    ENTER("fmi2DoStep", S_STEP_COMPLETE)
    (void)noSetFMUStatePriorToCurrentPoint;
    const char *fn = "fmi2DoStep";
    double t = in->s.time;
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize))
        return fail(in, fn, "communicationStepSize = %g must be a positive finite number", communicationStepSize);
    if (!isfinite(currentCommunicationPoint) || !(fabs(currentCommunicationPoint - t) <= 1e-12 * (1.0 + fabs(t))))
        return fail(in, fn, "currentCommunicationPoint = %.17g s differs from the FMU's time %.17g s", currentCommunicationPoint, t);
    double t_end = currentCommunicationPoint + communicationStepSize;
    if (in->stop_time_defined && t_end > in->stop_time + 1e-12 * (1.0 + fabs(in->stop_time)))
        return fail(in, fn, "the step to %.17g s goes past the stopTime %.17g s set in fmi2SetupExperiment", t_end, in->stop_time);
    Message err = {{0}};
    in->s.time = currentCommunicationPoint;
    if (!model_do_step(&in->s, &in->work, t_end, STEP_THROUGH, &err))
        return fail(in, fn, "%s", err.text);
    in->s.outputs_valid = 0;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    ENTER("fmi2CancelStep", S_ANY_BUT_FATAL)
    return fail(in, "fmi2CancelStep", "doStep runs synchronously: there is no step in progress to cancel");
}

static fmi2Status status_query(Instance *in, const char *fn, fmi2StatusKind s) {
    if (!allowed(in, fn, S_STEP_COMPLETE | S_STEP_FAILED | S_TERMINATED)) return fmi2Error;
    (void)s;
    return fmi2OK;
}

/* FMI 2.0 4.2.3: a status the slave cannot provide is answered with fmi2Discard */
static fmi2Status not_provided(Instance *in, const char *fn, const char *what) {
    log_status(in, fmi2Warning, "logStatusWarning", "%s: %s", fn, what);
    return fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Instance *in = (Instance *)c;
    if (status_query(in, "fmi2GetStatus", s) != fmi2OK) return fmi2Error;
    if (s != fmi2DoStepStatus || !value) return not_provided(in, "fmi2GetStatus", "only fmi2DoStepStatus is provided");
    *value = fmi2OK;
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Instance *in = (Instance *)c;
    if (status_query(in, "fmi2GetRealStatus", s) != fmi2OK) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || !value) return not_provided(in, "fmi2GetRealStatus", "only fmi2LastSuccessfulTime is provided");
    *value = in->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *in = (Instance *)c;
    (void)value;
    if (status_query(in, "fmi2GetIntegerStatus", s) != fmi2OK) return fmi2Error;
    return not_provided(in, "fmi2GetIntegerStatus", "no Integer status is provided");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *in = (Instance *)c;
    if (status_query(in, "fmi2GetBooleanStatus", s) != fmi2OK) return fmi2Error;
    if (s != fmi2Terminated || !value) return not_provided(in, "fmi2GetBooleanStatus", "only fmi2Terminated is provided");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Instance *in = (Instance *)c;
    (void)value;
    if (status_query(in, "fmi2GetStringStatus", s) != fmi2OK) return fmi2Error;
    return not_provided(in, "fmi2GetStringStatus", "no String status is provided (doStep is synchronous)");
}

/* ---------------------------------------------------------------- counters (builds for benchmarks) */

#if defined(COSIM_COUNTERS) && defined(MODEL_HAS_COUNTERS)
void model_counters(const ModelWork *w, long long *out, int n);
/* The kernel's counters since instantiation or fmi2Reset, in the order of cosim/contract.py KERNEL_COUNTERS;
 * only in a build with counters (cosim build --counters), never in the shipped binaries. */
__attribute__((visibility("default"))) int cosim_counters(fmi2Component c, long long *out, int n) {
    if (!c || !out) return -1;
    model_counters(&((Instance *)c)->work, out, n);
    return N_COUNTERS;
}
#endif
