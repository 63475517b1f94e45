/* Small FMI 2.0 FMUs for the compliance-suite tests, one model per build:
 *
 *   -DMODEL_OSCILLATOR  Model Exchange + Co-Simulation: a damped oscillator
 *                       der(x) = v, der(v) = -k x - c v + u, energy = (v^2 + k x^2) / 2
 *                       (states x, v; Co-Simulation integrates with classical RK4)
 *   -DMODEL_COUNTER     Co-Simulation only, Integer variables only: count = increment x the
 *                       whole seconds elapsed
 *
 *   -DACCEPT_NEGATIVE_STEP  the defect of returning fmi2OK from fmi2DoStep for a step <= 0
 *   -DSILENT                the defect of returning fmi2Error without calling the logger
 *
 * Each does what FMI 2.0 requires of it and no more: no units, parameters that accept any
 * value, no FMU state. The modelDescription.xml comes from tests/compliance/conftest.py.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#if defined(MODEL_OSCILLATOR)
enum { X, DER_X, V, DER_V, U, K, C, ENERGY, N_REAL };
enum { N_INTEGER = 1 };        /* none declared; C wants a size */
#define N_STATES 2
#elif defined(MODEL_COUNTER)
enum { N_REAL = 1 };           /* none declared */
enum { COUNT, INCREMENT, N_INTEGER };
#define N_STATES 0
#else
#error "define MODEL_OSCILLATOR or MODEL_COUNTER"
#endif

enum Phase { INSTANTIATED, INITIALISING, STEPPING, TERMINATED };

typedef struct {
    fmi2CallbackFunctions callbacks;
    char name[128];
    fmi2Type type;
    enum Phase phase;
    int logging;
    double time;
    double real[N_REAL];
    int integer[N_INTEGER];
} Instance;

static void report(Instance *inst, fmi2Status status, const char *format, ...) {
    char message[512];
    va_list args;
#if defined(SILENT)
    return;
#endif
    if (!inst->logging || !inst->callbacks.logger) return;
    va_start(args, format);
    vsnprintf(message, sizeof message, format, args);
    va_end(args);
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, status,
                           status == fmi2OK ? "logAll" : "logStatusError", "%s", message);
}

static void start_values(Instance *inst) {
    inst->time = 0.0;
#if defined(MODEL_OSCILLATOR)
    memset(inst->real, 0, sizeof inst->real);
    inst->real[X] = 1.0;
    inst->real[K] = 1.0;
    inst->real[C] = 0.1;
#else
    inst->integer[COUNT] = 0;
    inst->integer[INCREMENT] = 1;
#endif
}

static void evaluate(Instance *inst) {
#if defined(MODEL_OSCILLATOR)
    double *r = inst->real;
    r[DER_X] = r[V];
    r[DER_V] = -r[K] * r[X] - r[C] * r[V] + r[U];
    r[ENERGY] = 0.5 * (r[V] * r[V] + r[K] * r[X] * r[X]);
#else
    inst->integer[COUNT] = inst->integer[INCREMENT] * (int)floor(inst->time + 1e-9);
#endif
}

static void advance(Instance *inst, double h) {
#if defined(MODEL_OSCILLATOR)
    int n = (int)ceil(fabs(h) / 1e-3 - 1e-9), i;
    double dt = h / (n > 0 ? n : 1), *r = inst->real;
    for (i = 0; i < n; i++) {
        double x = r[X], v = r[V], kx[4], kv[4];
        kx[0] = v;                    kv[0] = -r[K] * x - r[C] * v + r[U];
        kx[1] = v + 0.5 * dt * kv[0]; kv[1] = -r[K] * (x + 0.5 * dt * kx[0]) - r[C] * kx[1] + r[U];
        kx[2] = v + 0.5 * dt * kv[1]; kv[2] = -r[K] * (x + 0.5 * dt * kx[1]) - r[C] * kx[2] + r[U];
        kx[3] = v + dt * kv[2];       kv[3] = -r[K] * (x + dt * kx[2]) - r[C] * kx[3] + r[U];
        r[X] = x + dt / 6 * (kx[0] + 2 * kx[1] + 2 * kx[2] + kx[3]);
        r[V] = v + dt / 6 * (kv[0] + 2 * kv[1] + 2 * kv[2] + kv[3]);
    }
#endif
    inst->time += h;
    evaluate(inst);
}

/* ---------------------------------------------------------------- common functions */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *callbacks, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance *inst;
    (void)guid; (void)resources; (void)visible;
#if !defined(MODEL_OSCILLATOR)
    if (type != fmi2CoSimulation) return NULL;
#endif
    inst = calloc(1, sizeof *inst);
    if (!inst) return NULL;
    inst->callbacks = *callbacks;
    snprintf(inst->name, sizeof inst->name, "%s", name ? name : "");
    inst->type = type;
    inst->logging = loggingOn;
    start_values(inst);
    evaluate(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String categories[]) {
    (void)n; (void)categories;
    ((Instance *)c)->logging = on;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    ((Instance *)c)->time = startTime;
    return fmi2OK;
}

static fmi2Status enter(fmi2Component c, enum Phase phase) {
    Instance *inst = c;
    if (phase == INSTANTIATED) start_values(inst);       /* fmi2Reset: as fmi2Instantiate left it */
    inst->phase = phase;
    evaluate(inst);
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return enter(c, INITIALISING); }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return enter(c, STEPPING); }
fmi2Status fmi2Terminate(fmi2Component c) { return enter(c, TERMINATED); }
fmi2Status fmi2Reset(fmi2Component c) { return enter(c, INSTANTIATED); }

/* fmi2Get<Type> and fmi2Set<Type> over one array of values, refusing unknown references */
#define ACCESSORS(Type, ctype, array, limit)                                                  \
    static fmi2Status check_##array(Instance *inst, const fmi2ValueReference vr[], size_t n) { \
        for (size_t i = 0; i < n; i++)                                                        \
            if (vr[i] >= (limit)) {                                                           \
                report(inst, fmi2Error, "no " #Type " variable has value reference %u", vr[i]); \
                return fmi2Error;                                                             \
            }                                                                                 \
        return fmi2OK;                                                                        \
    }                                                                                         \
    fmi2Status fmi2Get##Type(fmi2Component c, const fmi2ValueReference vr[], size_t n, ctype value[]) { \
        Instance *inst = c;                                                                   \
        if (check_##array(inst, vr, n) != fmi2OK) return fmi2Error;                           \
        evaluate(inst);                                                                       \
        for (size_t i = 0; i < n; i++) value[i] = inst->array[vr[i]];                         \
        return fmi2OK;                                                                        \
    }                                                                                         \
    fmi2Status fmi2Set##Type(fmi2Component c, const fmi2ValueReference vr[], size_t n, const ctype value[]) { \
        Instance *inst = c;                                                                   \
        if (check_##array(inst, vr, n) != fmi2OK) return fmi2Error;                           \
        for (size_t i = 0; i < n; i++) inst->array[vr[i]] = value[i];                         \
        return fmi2OK;                                                                        \
    }

ACCESSORS(Real, fmi2Real, real, N_REAL)
ACCESSORS(Integer, fmi2Integer, integer, N_INTEGER)

static fmi2Status none_of(fmi2Component c, size_t n, const char *type) {
    if (n == 0) return fmi2OK;
    report(c, fmi2Error, "the model has no %s variable", type);
    return fmi2Error;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean value[]) {
    (void)vr; (void)value;
    return none_of(c, n, "Boolean");
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean value[]) {
    (void)vr; (void)value;
    return none_of(c, n, "Boolean");
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    (void)vr; (void)value;
    return none_of(c, n, "String");
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    (void)vr; (void)value;
    return none_of(c, n, "String");
}

static fmi2Status unsupported(fmi2Component c, const char *function) {
    report(c, fmi2Error, "%s is not supported", function);
    return fmi2Error;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)state;
    return unsupported(c, "fmi2GetFMUstate");
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    (void)state;
    return unsupported(c, "fmi2SetFMUstate");
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)state;
    return unsupported(c, "fmi2FreeFMUstate");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate state, size_t *size) {
    (void)state; (void)size;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate state, fmi2Byte bytes[], size_t size) {
    (void)state; (void)bytes; (void)size;
    return unsupported(c, "fmi2SerializeFMUstate");
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *state) {
    (void)bytes; (void)size; (void)state;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference unknown[], size_t nUnknown,
                                        const fmi2ValueReference known[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)unknown; (void)nUnknown; (void)known; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ---------------------------------------------------------------- Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)n; (void)order; (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *inst = c;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst->phase != STEPPING) {
        report(inst, fmi2Error, "fmi2DoStep at t = %g before fmi2ExitInitializationMode", t);
        return fmi2Error;
    }
#if !defined(ACCEPT_NEGATIVE_STEP)
    if (!(h > 0)) {
        report(inst, fmi2Error, "fmi2DoStep: communicationStepSize = %g must be > 0", h);
        return fmi2Error;
    }
#endif
    inst->time = t;
    advance(inst, h);
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    if (s == fmi2LastSuccessfulTime) {
        *value = ((Instance *)c)->time;
        return fmi2OK;
    }
    return unsupported(c, "fmi2GetRealStatus");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetBooleanStatus");
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return unsupported(c, "fmi2GetStringStatus");
}

/* ---------------------------------------------------------------- Model Exchange */

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    (void)c;
    memset(info, 0, sizeof *info);
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    (void)c; (void)noSetFMUStatePriorToCurrentPoint;
    *enterEventMode = fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    ((Instance *)c)->time = time;
    return fmi2OK;
}

#if defined(MODEL_OSCILLATOR)
static const int STATE[N_STATES] = {X, V}, DERIVATIVE[N_STATES] = {DER_X, DER_V};
#else
static const int STATE[1] = {0}, DERIVATIVE[1] = {0};    /* nx must be 0: never read */
#endif

static fmi2Status check_states(Instance *inst, size_t nx) {
    if (nx != N_STATES) {
        report(inst, fmi2Error, "nx = %u, the model has %d continuous states", (unsigned)nx, N_STATES);
        return fmi2Error;
    }
    return fmi2OK;
}

/* x[i] to (into_model) or from the variable indices[i] */
static fmi2Status transfer(fmi2Component c, const int indices[], fmi2Real x[], size_t nx, int into_model) {
    Instance *inst = c;
    if (check_states(inst, nx) != fmi2OK) return fmi2Error;
    evaluate(inst);
    for (size_t i = 0; i < nx; i++) {
        if (into_model) inst->real[indices[i]] = x[i];
        else x[i] = inst->real[indices[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    return transfer(c, STATE, (fmi2Real *)x, nx, 1);
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    return transfer(c, STATE, x, nx, 0);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t nx) {
    return transfer(c, DERIVATIVE, dx, nx, 0);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real nominals[], size_t nx) {
    Instance *inst = c;
    if (check_states(inst, nx) != fmi2OK) return fmi2Error;
    for (size_t i = 0; i < nx; i++) nominals[i] = 1.0;
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real indicators[], size_t ni) {
    (void)c; (void)indicators;
    return ni == 0 ? fmi2OK : fmi2Error;
}
