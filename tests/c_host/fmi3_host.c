/* fmi3_host: a minimal, independent FMI 3.0 Co-Simulation host in plain C99 that lets the FMU
 * return early at its events and hands every event to Event Mode.
 *
 * Like fmu_host.c it includes none of the FMU's headers: the FMI 3.0 types and function signatures
 * are written out below from the standard, so that it checks the binary interface the way a
 * third-party importer would.
 *
 * usage: fmi3_host UNZIPDIR MODEL_IDENTIFIER INSTANTIATION_TOKEN STOP_TIME STEP_SIZE [options]
 *   -p VR=VALUE        set Float64 parameter VR to VALUE before initialization (repeatable)
 *   -u VR=VALUE@TIME   set Float64 input VR to VALUE in Step Mode at TIME, which becomes a
 *                      communication point (repeatable)
 *   -r VR              print Float64 variable VR   (repeatable, columns in the order given)
 *   -i VR              print Int32 variable VR
 *   -b VR              print Boolean variable VR as 0/1
 *
 * The FMU is instantiated with eventModeUsed and earlyReturnAllowed. The sequence, by hand:
 * fmi3InstantiateCoSimulation, parameters, fmi3EnterInitializationMode (stop time defined),
 * fmi3ExitInitializationMode, Event Mode (fmi3UpdateDiscreteStates until no update is needed),
 * fmi3EnterStepMode; then fmi3DoStep towards the next communication point (t_k = k STEP_SIZE, or an
 * input's TIME, the last one STOP_TIME). Where fmi3DoStep returns early, the host goes on from
 * lastSuccessfulTime; where it says eventHandlingNeeded, the host reads the outputs (the pre-event
 * values), calls fmi3EnterEventMode and fmi3UpdateDiscreteStates, reads them again (the post-event
 * values) and returns to Step Mode with fmi3EnterStepMode.
 *
 * stdout: "# ..." comment lines (the version, the columns), then
 *   "point,TIME,v1,v2,..."                       at t = 0 and at every communication point reached
 *   "event,TIME,EARLY,pre1,pre2,...,post1,post2,..." at every event (EARLY: 1 if fmi3DoStep
 *                                                returned early, 0 if the event fell on its end)
 *   "input,TIME,VR,VALUE"                        where an input is set
 * with values in %.17g. The FMU's log messages go to stderr.
 *
 * Exit status: 0 on success, 2 on bad usage, 3 if the FMU misbehaved (a call returned an
 * unexpected status, a function is missing, an early return that does not advance, ...). */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------- FMI 3.0 types (fmi3PlatformTypes.h) */

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef uint32_t fmi3ValueReference;
typedef double fmi3Float64;
typedef int32_t fmi3Int32;
typedef bool fmi3Boolean;
typedef const char *fmi3String;

typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;

typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, fmi3String, fmi3String);
typedef void (*fmi3IntermediateUpdateCallback)(fmi3InstanceEnvironment, fmi3Float64, fmi3Boolean, fmi3Boolean,
                                               fmi3Boolean, fmi3Boolean, fmi3Boolean *, fmi3Float64 *);

typedef const char *(*fmi3GetVersionT)(void);
typedef fmi3Instance (*fmi3InstantiateCoSimulationT)(fmi3String, fmi3String, fmi3String, fmi3Boolean, fmi3Boolean,
                                                     fmi3Boolean, fmi3Boolean, const fmi3ValueReference[], size_t,
                                                     fmi3InstanceEnvironment, fmi3LogMessageCallback,
                                                     fmi3IntermediateUpdateCallback);
typedef void (*fmi3FreeInstanceT)(fmi3Instance);
typedef fmi3Status (*fmi3EnterInitializationModeT)(fmi3Instance, fmi3Boolean, fmi3Float64, fmi3Float64, fmi3Boolean,
                                                   fmi3Float64);
typedef fmi3Status (*fmi3InstanceOnlyT)(fmi3Instance);
typedef fmi3Status (*fmi3SetFloat64T)(fmi3Instance, const fmi3ValueReference[], size_t, const fmi3Float64[], size_t);
typedef fmi3Status (*fmi3GetFloat64T)(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Float64[], size_t);
typedef fmi3Status (*fmi3GetInt32T)(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Int32[], size_t);
typedef fmi3Status (*fmi3GetBooleanT)(fmi3Instance, const fmi3ValueReference[], size_t, fmi3Boolean[], size_t);
typedef fmi3Status (*fmi3UpdateDiscreteStatesT)(fmi3Instance, fmi3Boolean *, fmi3Boolean *, fmi3Boolean *,
                                                fmi3Boolean *, fmi3Boolean *, fmi3Float64 *);
typedef fmi3Status (*fmi3DoStepT)(fmi3Instance, fmi3Float64, fmi3Float64, fmi3Boolean, fmi3Boolean *, fmi3Boolean *,
                                  fmi3Boolean *, fmi3Float64 *);

typedef struct {
    fmi3GetVersionT GetVersion;
    fmi3InstantiateCoSimulationT InstantiateCoSimulation;
    fmi3FreeInstanceT FreeInstance;
    fmi3EnterInitializationModeT EnterInitializationMode;
    fmi3InstanceOnlyT ExitInitializationMode;
    fmi3InstanceOnlyT EnterEventMode;
    fmi3InstanceOnlyT EnterStepMode;
    fmi3InstanceOnlyT Terminate;
    fmi3SetFloat64T SetFloat64;
    fmi3GetFloat64T GetFloat64;
    fmi3GetInt32T GetInt32;
    fmi3GetBooleanT GetBoolean;
    fmi3UpdateDiscreteStatesT UpdateDiscreteStates;
    fmi3DoStepT DoStep;
} Api;

/* ---------------------------------------------------------------- host side */

#define MAX_VARS 64
/* early returns at one instant before the host calls it a loop (an accumulation's last impacts are
 * distinct instants; a new input opens a contact once) */
#define MAX_RETURNS_AT_ONE_INSTANT 16

static const char *status_name(fmi3Status s) {
    switch (s) {
    case fmi3OK: return "fmi3OK";
    case fmi3Warning: return "fmi3Warning";
    case fmi3Discard: return "fmi3Discard";
    case fmi3Error: return "fmi3Error";
    case fmi3Fatal: return "fmi3Fatal";
    default: return "(not an fmi3Status)";
    }
}

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env;
    fprintf(stderr, "%s (%s): %s\n", status_name(status), category ? category : "?", message ? message : "");
}

static void *resolve(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmi3_host: the binary does not export %s: %s\n", name, dlerror());
        exit(3);
    }
    return p;
}

/* dlsym returns an object pointer; copy its bits into the function pointer (POSIX guarantees
 * they have the same representation) */
#define RESOLVE(field, name)                     \
    do {                                         \
        void *p_ = resolve(lib, name);           \
        memcpy(&api.field, &p_, sizeof p_);      \
    } while (0)

static void check(fmi3Status s, const char *call, double t) {
    if (s != fmi3OK) {
        fprintf(stderr, "fmi3_host: %s at t = %.17g s returned %s\n", call, t, status_name(s));
        exit(3);
    }
}

static int parse_vr(const char *s, fmi3ValueReference *vr) {
    char *end;
    unsigned long x = strtoul(s, &end, 10);
    if (end == s || *end) return 0;
    *vr = (fmi3ValueReference)x;
    return 1;
}

/* "VR=VALUE" (and "@TIME" if `time` is not NULL) */
static int parse_assignment(const char *arg, fmi3ValueReference *vr, double *value, double *time) {
    char buf[64], *end;
    const char *eq = strchr(arg, '=');
    if (!eq || (size_t)(eq - arg) >= sizeof buf) return 0;
    memcpy(buf, arg, (size_t)(eq - arg));
    buf[eq - arg] = 0;
    if (!parse_vr(buf, vr)) return 0;
    *value = strtod(eq + 1, &end);
    if (end == eq + 1) return 0;
    if (!time) return *end == 0;
    if (*end != '@') return 0;
    const char *at = end + 1;
    *time = strtod(at, &end);
    return end != at && *end == 0 && *time >= 0.0;
}

static int usage(void) {
    fprintf(stderr, "usage: fmi3_host UNZIPDIR MODEL_IDENTIFIER INSTANTIATION_TOKEN STOP_TIME STEP_SIZE "
                    "[-p VR=VALUE]... [-u VR=VALUE@TIME]... [-r VR]... [-i VR]... [-b VR]...\n");
    return 2;
}

typedef struct {
    char kind; /* 'r', 'i' or 'b' */
    fmi3ValueReference vr;
} Column;

typedef struct {
    fmi3ValueReference vr;
    double value, time;
    int applied;
} InputChange;

/* the values of the columns, printed after a comma each */
static void print_values(const Api *api, fmi3Instance c, double t, const Column *cols, int ncols) {
    for (int k = 0; k < ncols; k++) {
        fmi3ValueReference vr = cols[k].vr;
        if (cols[k].kind == 'r') {
            fmi3Float64 x;
            check(api->GetFloat64(c, &vr, 1, &x, 1), "fmi3GetFloat64", t);
            printf(",%.17g", x);
        } else if (cols[k].kind == 'i') {
            fmi3Int32 x;
            check(api->GetInt32(c, &vr, 1, &x, 1), "fmi3GetInt32", t);
            printf(",%ld", (long)x);
        } else {
            fmi3Boolean x;
            check(api->GetBoolean(c, &vr, 1, &x, 1), "fmi3GetBoolean", t);
            printf(",%d", x ? 1 : 0);
        }
    }
}

/* Event Mode until the FMU needs no more updates; returns terminateSimulation */
static int update_discrete_states(const Api *api, fmi3Instance c, double t) {
    fmi3Boolean again = true, terminate = false, nominals, values, next_defined;
    fmi3Float64 next_time;
    for (int k = 0; again && !terminate; k++) {
        if (k == MAX_RETURNS_AT_ONE_INSTANT) {
            fprintf(stderr, "fmi3_host: fmi3UpdateDiscreteStates at t = %.17g s still needs an update after %d "
                            "calls\n", t, k);
            exit(3);
        }
        check(api->UpdateDiscreteStates(c, &again, &terminate, &nominals, &values, &next_defined, &next_time),
              "fmi3UpdateDiscreteStates", t);
    }
    return terminate;
}

int main(int argc, char **argv) {
    if (argc < 6) return usage();
    const char *dir = argv[1], *model = argv[2], *token = argv[3];
    char *end;
    double stop = strtod(argv[4], &end);
    if (*end || !(stop > 0.0)) return usage();
    double step = strtod(argv[5], &end);
    if (*end || !(step > 0.0)) return usage();

    fmi3ValueReference pvr[MAX_VARS];
    fmi3Float64 pval[MAX_VARS];
    InputChange inputs[MAX_VARS];
    int np = 0, ninputs = 0, ncols = 0;
    Column cols[MAX_VARS];
    for (int a = 6; a < argc; a++) {
        if (a + 1 >= argc) return usage();
        const char *opt = argv[a], *arg = argv[++a];
        if (!strcmp(opt, "-p")) {
            if (np == MAX_VARS || !parse_assignment(arg, &pvr[np], &pval[np], NULL)) return usage();
            np++;
        } else if (!strcmp(opt, "-u")) {
            InputChange *in = &inputs[ninputs];
            if (ninputs == MAX_VARS || !parse_assignment(arg, &in->vr, &in->value, &in->time)) return usage();
            in->applied = 0;
            ninputs++;
        } else if (!strcmp(opt, "-r") || !strcmp(opt, "-i") || !strcmp(opt, "-b")) {
            if (ncols == MAX_VARS || !parse_vr(arg, &cols[ncols].vr)) return usage();
            cols[ncols++].kind = opt[1];
        } else {
            return usage();
        }
    }

    /* ---- load the binary and resolve every function used */
    char so[4096], resources[4096];
    if (snprintf(so, sizeof so, "%s/binaries/x86_64-linux/%s.so", dir, model) >= (int)sizeof so) return usage();
    if (snprintf(resources, sizeof resources, "%s/resources/", dir) >= (int)sizeof resources) return usage();
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi3_host: dlopen(%s, RTLD_NOW) failed: %s\n", so, dlerror());
        return 3;
    }
    Api api;
    RESOLVE(GetVersion, "fmi3GetVersion");
    RESOLVE(InstantiateCoSimulation, "fmi3InstantiateCoSimulation");
    RESOLVE(FreeInstance, "fmi3FreeInstance");
    RESOLVE(EnterInitializationMode, "fmi3EnterInitializationMode");
    RESOLVE(ExitInitializationMode, "fmi3ExitInitializationMode");
    RESOLVE(EnterEventMode, "fmi3EnterEventMode");
    RESOLVE(EnterStepMode, "fmi3EnterStepMode");
    RESOLVE(Terminate, "fmi3Terminate");
    RESOLVE(SetFloat64, "fmi3SetFloat64");
    RESOLVE(GetFloat64, "fmi3GetFloat64");
    RESOLVE(GetInt32, "fmi3GetInt32");
    RESOLVE(GetBoolean, "fmi3GetBoolean");
    RESOLVE(UpdateDiscreteStates, "fmi3UpdateDiscreteStates");
    RESOLVE(DoStep, "fmi3DoStep");
    printf("# fmi3GetVersion=%s\n", api.GetVersion());

    fmi3Instance c = api.InstantiateCoSimulation("host", token, resources, false, true, true, true, NULL, 0, NULL,
                                                 logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3_host: fmi3InstantiateCoSimulation returned NULL\n");
        return 3;
    }

    /* ---- initialization, then Event Mode (eventModeUsed) and Step Mode */
    double t = 0.0;
    if (np > 0) check(api.SetFloat64(c, pvr, (size_t)np, pval, (size_t)np), "fmi3SetFloat64 (parameters)", t);
    check(api.EnterInitializationMode(c, false, 0.0, 0.0, true, stop), "fmi3EnterInitializationMode", t);
    check(api.ExitInitializationMode(c), "fmi3ExitInitializationMode", t);
    int terminated = update_discrete_states(&api, c, t);
    check(api.EnterStepMode(c), "fmi3EnterStepMode", t);

    printf("# columns: time");
    for (int k = 0; k < ncols; k++) printf(",%c%u", cols[k].kind, (unsigned)cols[k].vr);
    putchar('\n');
    printf("point,%.17g", t);
    print_values(&api, c, t, cols, ncols);
    putchar('\n');

    /* ---- the communication points t_k = k * step (the last one stop) and the inputs' times */
    long k = 1, returns_here = 0;
    double last_return = -1.0;
    while (!terminated && t < stop) {
        for (int i = 0; i < ninputs; i++)
            if (!inputs[i].applied && inputs[i].time <= t) {
                check(api.SetFloat64(c, &inputs[i].vr, 1, &inputs[i].value, 1), "fmi3SetFloat64 (input)", t);
                inputs[i].applied = 1;
                printf("input,%.17g,%u,%.17g\n", t, (unsigned)inputs[i].vr, inputs[i].value);
            }
        while (k * step <= t) k++;
        double next = k * step < stop ? k * step : stop;
        for (int i = 0; i < ninputs; i++)
            if (!inputs[i].applied && inputs[i].time > t && inputs[i].time < next) next = inputs[i].time;

        fmi3Boolean event = false, terminate = false, early = false;
        fmi3Float64 last_ok = t;
        check(api.DoStep(c, t, next - t, true, &event, &terminate, &early, &last_ok), "fmi3DoStep", t);
        if (early) {
            if (!(last_ok >= t && last_ok < next)) {
                fprintf(stderr, "fmi3_host: fmi3DoStep(%.17g, %.17g) returned early with lastSuccessfulTime = "
                                "%.17g s outside [t, t + h)\n", t, next - t, last_ok);
                return 3;
            }
            returns_here = last_ok == last_return ? returns_here + 1 : 1;
            last_return = last_ok;
            if (returns_here > MAX_RETURNS_AT_ONE_INSTANT) {
                fprintf(stderr, "fmi3_host: fmi3DoStep returned early at t = %.17g s %ld times\n", last_ok,
                        returns_here);
                return 3;
            }
            t = last_ok;
        } else {
            t = next;
        }
        if (terminate) terminated = 1;
        if (event) {
            printf("event,%.17g,%d", t, early ? 1 : 0);
            print_values(&api, c, t, cols, ncols);         /* before the event is applied */
            check(api.EnterEventMode(c), "fmi3EnterEventMode", t);
            if (update_discrete_states(&api, c, t)) terminated = 1;
            print_values(&api, c, t, cols, ncols);         /* after it */
            putchar('\n');
            if (!terminated) check(api.EnterStepMode(c), "fmi3EnterStepMode", t);
        }
        if (!early) {
            printf("point,%.17g", t);
            print_values(&api, c, t, cols, ncols);
            putchar('\n');
        }
    }

    check(api.Terminate(c), "fmi3Terminate", t);
    api.FreeInstance(c);
    dlclose(lib);
    return 0;
}
