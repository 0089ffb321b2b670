/* fmu_host: a minimal, independent FMI 2.0 Co-Simulation host in plain C99.
 *
 * It deliberately includes none of the FMU's headers: the FMI 2.0 types and function signatures
 * are written out below from the standard, so that it checks the binary interface the way a
 * third-party importer would.
 *
 * usage: fmu_host UNZIPDIR MODEL_IDENTIFIER GUID STOP_TIME STEP_SIZE [options]
 *   -p VR=VALUE   set Real parameter/input VR to VALUE before initialization (repeatable)
 *   -r VR         print Real variable VR        (repeatable, columns in the order given)
 *   -i VR         print Integer variable VR
 *   -b VR         print Boolean variable VR as 0/1
 *
 * stdout: "# ..." comment lines (the error-path result, the header), then one CSV line
 * "time,value1,value2,..." at t = 0 (after initialization) and after every step; values in %.17g.
 * The FMU's log messages go to stderr.
 *
 * Communication points are t_k = k * STEP_SIZE and the step passed to fmi2DoStep is
 * t_{k+1} - t_k (as FMPy does), the last one ending exactly at STOP_TIME.
 *
 * Exit status: 0 on success, 2 on bad usage, 3 if the FMU misbehaved (a call returned an
 * unexpected status, a function is missing, ...). */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---------------------------------------------------------------- FMI 2.0 types (fmi2TypesPlatform.h) */

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Char;
typedef const fmi2Char *fmi2String;

typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;

typedef void (*fmi2CallbackLogger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
typedef void *(*fmi2CallbackAllocateMemory)(size_t, size_t);
typedef void (*fmi2CallbackFreeMemory)(void *);
typedef void (*fmi2StepFinished)(fmi2ComponentEnvironment, fmi2Status);

typedef struct {
    fmi2CallbackLogger logger;
    fmi2CallbackAllocateMemory allocateMemory;
    fmi2CallbackFreeMemory freeMemory;
    fmi2StepFinished stepFinished;
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;

typedef const char *(*fmi2GetVersionT)(void);
typedef const char *(*fmi2GetTypesPlatformT)(void);
typedef fmi2Component (*fmi2InstantiateT)(fmi2String, fmi2Type, fmi2String, fmi2String, const fmi2CallbackFunctions *,
                                          fmi2Boolean, fmi2Boolean);
typedef void (*fmi2FreeInstanceT)(fmi2Component);
typedef fmi2Status (*fmi2SetupExperimentT)(fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean, fmi2Real);
typedef fmi2Status (*fmi2ComponentOnlyT)(fmi2Component);
typedef fmi2Status (*fmi2SetRealT)(fmi2Component, const fmi2ValueReference[], size_t, const fmi2Real[]);
typedef fmi2Status (*fmi2GetRealT)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Real[]);
typedef fmi2Status (*fmi2GetIntegerT)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Integer[]);
typedef fmi2Status (*fmi2GetBooleanT)(fmi2Component, const fmi2ValueReference[], size_t, fmi2Boolean[]);
typedef fmi2Status (*fmi2DoStepT)(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean);

typedef struct {
    fmi2GetVersionT GetVersion;
    fmi2GetTypesPlatformT GetTypesPlatform;
    fmi2InstantiateT Instantiate;
    fmi2FreeInstanceT FreeInstance;
    fmi2SetupExperimentT SetupExperiment;
    fmi2ComponentOnlyT EnterInitializationMode;
    fmi2ComponentOnlyT ExitInitializationMode;
    fmi2ComponentOnlyT Terminate;
    fmi2ComponentOnlyT Reset;
    fmi2SetRealT SetReal;
    fmi2GetRealT GetReal;
    fmi2GetIntegerT GetInteger;
    fmi2GetBooleanT GetBoolean;
    fmi2DoStepT DoStep;
} Api;

/* ---------------------------------------------------------------- host side */

#define MAX_VARS 64

static const char *status_name(fmi2Status s) {
    switch (s) {
    case fmi2OK: return "fmi2OK";
    case fmi2Warning: return "fmi2Warning";
    case fmi2Discard: return "fmi2Discard";
    case fmi2Error: return "fmi2Error";
    case fmi2Fatal: return "fmi2Fatal";
    case fmi2Pending: return "fmi2Pending";
    default: return "(not an fmi2Status)";
    }
}

static int n_log_messages = 0;

/* The message is a format string per the standard; the arguments follow it. */
static void logger(fmi2ComponentEnvironment env, fmi2String instance, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env;
    va_list ap;
    n_log_messages++;
    fprintf(stderr, "[%s] %s (%s): ", instance ? instance : "?", status_name(status), category ? category : "?");
    va_start(ap, message);
    if (message) vfprintf(stderr, message, ap);
    va_end(ap);
    fputc('\n', stderr);
}

static void *resolve(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmu_host: the binary does not export %s: %s\n", name, dlerror());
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

static void check(fmi2Status s, const char *call) {
    if (s != fmi2OK) {
        fprintf(stderr, "fmu_host: %s returned %s\n", call, status_name(s));
        exit(3);
    }
}

static int parse_vr(const char *s, fmi2ValueReference *vr) {
    char *end;
    unsigned long x = strtoul(s, &end, 10);
    if (end == s || *end) return 0;
    *vr = (fmi2ValueReference)x;
    return 1;
}

static int usage(void) {
    fprintf(stderr, "usage: fmu_host UNZIPDIR MODEL_IDENTIFIER GUID STOP_TIME STEP_SIZE "
                    "[-p VR=VALUE]... [-r VR]... [-i VR]... [-b VR]...\n");
    return 2;
}

typedef struct {
    char kind; /* 'r', 'i' or 'b' */
    fmi2ValueReference vr;
} Column;

static void print_row(const Api *api, fmi2Component c, double t, const Column *cols, int ncols) {
    printf("%.17g", t);
    for (int k = 0; k < ncols; k++) {
        fmi2ValueReference vr = cols[k].vr;
        if (cols[k].kind == 'r') {
            fmi2Real x;
            check(api->GetReal(c, &vr, 1, &x), "fmi2GetReal");
            printf(",%.17g", x);
        } else if (cols[k].kind == 'i') {
            fmi2Integer x;
            check(api->GetInteger(c, &vr, 1, &x), "fmi2GetInteger");
            printf(",%d", x);
        } else {
            fmi2Boolean x;
            check(api->GetBoolean(c, &vr, 1, &x), "fmi2GetBoolean");
            printf(",%d", x ? 1 : 0);
        }
    }
    putchar('\n');
}

int main(int argc, char **argv) {
    if (argc < 6) return usage();
    const char *dir = argv[1], *model = argv[2], *guid = argv[3];
    char *end;
    double stop = strtod(argv[4], &end);
    if (*end || !(stop > 0.0)) return usage();
    double step = strtod(argv[5], &end);
    if (*end || !(step > 0.0)) return usage();

    fmi2ValueReference pvr[MAX_VARS];
    fmi2Real pval[MAX_VARS];
    int np = 0, ncols = 0;
    Column cols[MAX_VARS];
    for (int a = 6; a < argc; a++) {
        if (a + 1 >= argc) return usage();
        const char *opt = argv[a], *arg = argv[++a];
        if (!strcmp(opt, "-p")) {
            char buf[64];
            const char *eq = strchr(arg, '=');
            if (!eq || np == MAX_VARS || (size_t)(eq - arg) >= sizeof buf) return usage();
            memcpy(buf, arg, (size_t)(eq - arg));
            buf[eq - arg] = 0;
            if (!parse_vr(buf, &pvr[np])) return usage();
            pval[np] = strtod(eq + 1, &end);
            if (*end || end == eq + 1) return usage();
            np++;
        } else if (!strcmp(opt, "-r") || !strcmp(opt, "-i") || !strcmp(opt, "-b")) {
            if (ncols == MAX_VARS || !parse_vr(arg, &cols[ncols].vr)) return usage();
            cols[ncols++].kind = opt[1];
        } else {
            return usage();
        }
    }

    /* ---- load the binary and resolve every function used */
    char so[4096], resources[4096];
    if (snprintf(so, sizeof so, "%s/binaries/linux64/%s.so", dir, model) >= (int)sizeof so) return usage();
    if (snprintf(resources, sizeof resources, "file://%s/resources", dir) >= (int)sizeof resources) return usage();
    void *lib = dlopen(so, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmu_host: dlopen(%s, RTLD_NOW) failed: %s\n", so, dlerror());
        return 3;
    }
    Api api;
    RESOLVE(GetVersion, "fmi2GetVersion");
    RESOLVE(GetTypesPlatform, "fmi2GetTypesPlatform");
    RESOLVE(Instantiate, "fmi2Instantiate");
    RESOLVE(FreeInstance, "fmi2FreeInstance");
    RESOLVE(SetupExperiment, "fmi2SetupExperiment");
    RESOLVE(EnterInitializationMode, "fmi2EnterInitializationMode");
    RESOLVE(ExitInitializationMode, "fmi2ExitInitializationMode");
    RESOLVE(Terminate, "fmi2Terminate");
    RESOLVE(Reset, "fmi2Reset");
    RESOLVE(SetReal, "fmi2SetReal");
    RESOLVE(GetReal, "fmi2GetReal");
    RESOLVE(GetInteger, "fmi2GetInteger");
    RESOLVE(GetBoolean, "fmi2GetBoolean");
    RESOLVE(DoStep, "fmi2DoStep");
    printf("# fmi2GetVersion=%s fmi2GetTypesPlatform=%s\n", api.GetVersion(), api.GetTypesPlatform());

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};

    /* ---- error path 1: a wrong GUID must be refused with NULL (and a message), not accepted */
    int before = n_log_messages;
    fmi2Component bad = api.Instantiate("wrong_guid", fmi2CoSimulation, "{not-the-guid}", resources, &cb, 0, 0);
    if (bad) {
        printf("# error-path FAILED: fmi2Instantiate accepted a wrong GUID\n");
        api.FreeInstance(bad);
        return 3;
    }
    printf("# error-path: fmi2Instantiate with a wrong GUID returned NULL (%d message(s) logged)\n", n_log_messages - before);

    fmi2Component c = api.Instantiate("host", fmi2CoSimulation, guid, resources, &cb, 0, 0);
    if (!c) {
        fprintf(stderr, "fmu_host: fmi2Instantiate returned NULL\n");
        return 3;
    }

    /* ---- error path 2: fmi2DoStep before initialization must be fmi2Error, then fmi2Reset recovers */
    before = n_log_messages;
    fmi2Status s = api.DoStep(c, 0.0, step, 1);
    if (s != fmi2Error) {
        printf("# error-path FAILED: fmi2DoStep before initialization returned %s\n", status_name(s));
        return 3;
    }
    printf("# error-path: fmi2DoStep before initialization returned fmi2Error (%d message(s) logged)\n", n_log_messages - before);
    check(api.Reset(c), "fmi2Reset after the refused fmi2DoStep");
    printf("# error-path: fmi2Reset returned fmi2OK\n");

    /* ---- initialization */
    check(api.SetupExperiment(c, 0, 0.0, 0.0, 1, stop), "fmi2SetupExperiment");
    if (np > 0) check(api.SetReal(c, pvr, (size_t)np, pval), "fmi2SetReal (parameters)");
    check(api.EnterInitializationMode(c), "fmi2EnterInitializationMode");
    check(api.ExitInitializationMode(c), "fmi2ExitInitializationMode");

    printf("# time");
    for (int k = 0; k < ncols; k++) printf(",%c%u", cols[k].kind, cols[k].vr);
    putchar('\n');

    /* ---- fixed-step loop */
    long n = (long)(stop / step); /* the last step, possibly shorter, ends at stop */
    if (stop - n * step > 1e-9 * step) n++;
    double t = 0.0;
    print_row(&api, c, t, cols, ncols);
    for (long k = 1; k <= n; k++) {
        double next = k == n ? stop : k * step;
        if (next > stop) next = stop;
        check(api.DoStep(c, t, next - t, 1), "fmi2DoStep");
        t = next;
        print_row(&api, c, t, cols, ncols);
    }

    check(api.Terminate(c), "fmi2Terminate");
    api.FreeInstance(c);
    dlclose(lib);
    return 0;
}
