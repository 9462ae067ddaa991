/* A native FMI master for the memory checks (tests/native/valgrind.sh, docs/reliability.md):
 * loads the FMU binary with dlopen and drives every lifecycle function, so that valgrind's
 * memcheck sees each allocation the FMU makes and each byte it reads.
 *
 *   host FMU_DIR [--fmi3 FMI3_DIR] [--reference CSV] [--cycles N] [--keep-loaded]
 *        [--reloads N] [--stale-handles] [--leak-one-instance] [--invalid-read] [--verbose]
 *
 * FMU_DIR is an extracted FMI 2.0 archive: the binary, the GUID, the default experiment, the
 * number of states and every value reference are read from its modelDescription.xml by name, so
 * a change of the variable table cannot silently point the host at other variables. FMI3_DIR
 * (optional) is the extracted FMI 3.0 archive: its binary is the same file, its token and
 * value references are read from its own modelDescription.xml. CSV (optional) is the reference
 * trajectory of the default experiment (tests/data/default_reduced.csv); the 100 s run is
 * checked against it within the trajectory bounds the Rust reference test uses.
 *
 * What it prints on stdout is the scenario's values at every 10 s, in %a (exact bits), so that
 * the run under valgrind can be compared byte for byte with the run without it.
 *
 * --keep-loaded     no dlclose at the end: the FMU's process-wide tables (the variable table
 *                   and others) and anything an instance still holds stay reachable. Unloaded,
 *                   the FMU frees its tables (docs/reliability.md, Memory), so valgrind.sh
 *                   unloads by default and counts any byte the unload leaves as lost.
 * --reloads N       before the main run: N times load, one cycle, unload.
 * --stale-handles   calls with a freed instance, a freed FMU state, a second free and a pointer
 *                   that was never an instance; each must return fmi2Error. Undefined behaviour
 *                   until the FMU checks handles against a registry, so off by default.
 * --leak-one-instance, --leak-host-buffer, --invalid-read
 *                   deliberate defects: an instance never freed (the FMU's handle registry still
 *                   holds it, so memcheck counts it reachable, not lost); a block the host
 *                   allocates and drops (definitely lost); a read one byte past a buffer. With
 *                   the last two the check must fail: they prove it can.
 *
 * Exit status: 0 when every check passed, 1 with a message naming the failed check. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- FMI 2.0 types (fmi2TypesPlatform.h, fmi2FunctionTypes.h) ---- */
typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef void *fmi2FMUstate;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef char fmi2Byte;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;
typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;

/* ---- FMI 3.0 types (fmi3PlatformTypes.h, fmi3FunctionTypes.h) ---- */
typedef void *fmi3Instance;
typedef void *fmi3FMUState;
typedef uint32_t fmi3ValueReference;
typedef uint8_t fmi3Byte;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef void (*fmi3LogMessageCallback)(void *, fmi3Status, const char *, const char *);

static void fail(const char *what, int line) {
    fprintf(stderr, "host: check failed (host.c:%d): %s\n", line, what);
    exit(1);
}
#define CHECK(e) ((e) ? (void)0 : fail(#e, __LINE__))
#define OK2(call) CHECK((call) == fmi2OK)
#define OK3(call) CHECK((call) == fmi3OK)

/* ---- the FMU's functions ---- */
static void *lib;
static void *sym(const char *name) {
    void *f = dlsym(lib, name);
    if (!f) {
        fprintf(stderr, "host: %s not exported: %s\n", name, dlerror());
        exit(1);
    }
    return f;
}
#define F(ret, name, ...) static ret (*name)(__VA_ARGS__);
F(fmi2Component, fmi2Instantiate, fmi2String, fmi2Type, fmi2String, fmi2String,
  const fmi2CallbackFunctions *, fmi2Boolean, fmi2Boolean)
F(void, fmi2FreeInstance, fmi2Component)
F(fmi2Status, fmi2SetDebugLogging, fmi2Component, fmi2Boolean, size_t, const fmi2String *)
F(fmi2Status, fmi2SetupExperiment, fmi2Component, fmi2Boolean, fmi2Real, fmi2Real, fmi2Boolean,
  fmi2Real)
F(fmi2Status, fmi2EnterInitializationMode, fmi2Component)
F(fmi2Status, fmi2ExitInitializationMode, fmi2Component)
F(fmi2Status, fmi2Terminate, fmi2Component)
F(fmi2Status, fmi2Reset, fmi2Component)
F(fmi2Status, fmi2GetReal, fmi2Component, const fmi2ValueReference *, size_t, fmi2Real *)
F(fmi2Status, fmi2SetReal, fmi2Component, const fmi2ValueReference *, size_t, const fmi2Real *)
F(fmi2Status, fmi2GetFMUstate, fmi2Component, fmi2FMUstate *)
F(fmi2Status, fmi2SetFMUstate, fmi2Component, fmi2FMUstate)
F(fmi2Status, fmi2FreeFMUstate, fmi2Component, fmi2FMUstate *)
F(fmi2Status, fmi2SerializedFMUstateSize, fmi2Component, fmi2FMUstate, size_t *)
F(fmi2Status, fmi2SerializeFMUstate, fmi2Component, fmi2FMUstate, fmi2Byte *, size_t)
F(fmi2Status, fmi2DeSerializeFMUstate, fmi2Component, const fmi2Byte *, size_t, fmi2FMUstate *)
F(fmi2Status, fmi2DoStep, fmi2Component, fmi2Real, fmi2Real, fmi2Boolean)
F(fmi2Status, fmi2EnterEventMode, fmi2Component)
F(fmi2Status, fmi2NewDiscreteStates, fmi2Component, fmi2EventInfo *)
F(fmi2Status, fmi2EnterContinuousTimeMode, fmi2Component)
F(fmi2Status, fmi2CompletedIntegratorStep, fmi2Component, fmi2Boolean, fmi2Boolean *,
  fmi2Boolean *)
F(fmi2Status, fmi2SetTime, fmi2Component, fmi2Real)
F(fmi2Status, fmi2SetContinuousStates, fmi2Component, const fmi2Real *, size_t)
F(fmi2Status, fmi2GetDerivatives, fmi2Component, fmi2Real *, size_t)
F(fmi2Status, fmi2GetEventIndicators, fmi2Component, fmi2Real *, size_t)
F(fmi2Status, fmi2GetContinuousStates, fmi2Component, fmi2Real *, size_t)
F(fmi2Status, fmi2GetNominalsOfContinuousStates, fmi2Component, fmi2Real *, size_t)
F(fmi2Status, fmi2GetDirectionalDerivative, fmi2Component, const fmi2ValueReference *, size_t,
  const fmi2ValueReference *, size_t, const fmi2Real *, fmi2Real *)
F(fmi3Instance, fmi3InstantiateCoSimulation, const char *, const char *, const char *, bool, bool,
  bool, bool, const fmi3ValueReference *, size_t, void *, fmi3LogMessageCallback, void *)
F(void, fmi3FreeInstance, fmi3Instance)
F(fmi3Status, fmi3EnterInitializationMode, fmi3Instance, bool, double, double, bool, double)
F(fmi3Status, fmi3ExitInitializationMode, fmi3Instance)
F(fmi3Status, fmi3DoStep, fmi3Instance, double, double, bool, bool *, bool *, bool *, double *)
F(fmi3Status, fmi3GetFloat64, fmi3Instance, const fmi3ValueReference *, size_t, double *, size_t)
F(fmi3Status, fmi3SetFloat64, fmi3Instance, const fmi3ValueReference *, size_t, const double *,
  size_t)
F(fmi3Status, fmi3GetFMUState, fmi3Instance, fmi3FMUState *)
F(fmi3Status, fmi3SetFMUState, fmi3Instance, fmi3FMUState)
F(fmi3Status, fmi3FreeFMUState, fmi3Instance, fmi3FMUState *)
F(fmi3Status, fmi3SerializedFMUStateSize, fmi3Instance, fmi3FMUState, size_t *)
F(fmi3Status, fmi3SerializeFMUState, fmi3Instance, fmi3FMUState, fmi3Byte *, size_t)
F(fmi3Status, fmi3DeserializeFMUState, fmi3Instance, const fmi3Byte *, size_t, fmi3FMUState *)
F(fmi3Status, fmi3Reset, fmi3Instance)
F(fmi3Status, fmi3Terminate, fmi3Instance)
#undef F
#define LOAD(name) (*(void **)&name = sym(#name))

/* ---- modelDescription.xml, read as text (the host needs a few attributes only) ---- */
static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    if (!f) {
        fprintf(stderr, "host: cannot open %s\n", path);
        exit(1);
    }
    fseek(f, 0, SEEK_END);
    long n = ftell(f);
    fseek(f, 0, SEEK_SET);
    char *s = malloc((size_t)n + 1);
    CHECK(s && fread(s, 1, (size_t)n, f) == (size_t)n);
    s[n] = 0;
    fclose(f);
    return s;
}

/* The value of attribute `attr` in the first tag at or after `from`, copied into `out`. */
static bool attribute(const char *from, const char *attr, char *out, size_t size) {
    char key[64];
    snprintf(key, sizeof key, " %s=\"", attr);
    const char *end = strchr(from, '>');
    const char *p = strstr(from, key);
    if (!p || (end && p > end)) return false;
    p += strlen(key);
    const char *q = strchr(p, '"');
    if (!q || (size_t)(q - p) >= size) return false;
    memcpy(out, p, (size_t)(q - p));
    out[q - p] = 0;
    return true;
}

static void required_attribute(const char *from, const char *attr, char *out, size_t size) {
    if (!from || !attribute(from, attr, out, size)) {
        fprintf(stderr, "host: modelDescription.xml has no %s\n", attr);
        exit(1);
    }
}

/* The value reference of the variable `name` (FMI 2.0 <ScalarVariable name=...> or FMI 3.0
 * <Float64 name=...>): found by name, never assumed. */
static unsigned vr_of(const char *xml, const char *name) {
    char key[128], vr[32];
    snprintf(key, sizeof key, " name=\"%s\"", name);
    const char *p = strstr(xml, key);
    if (!p || !attribute(p, "valueReference", vr, sizeof vr)) {
        fprintf(stderr, "host: no variable %s in modelDescription.xml\n", name);
        exit(1);
    }
    return (unsigned)strtoul(vr, NULL, 10);
}

/* The number of continuous states: the <Unknown> entries of <ModelStructure><Derivatives>. */
static size_t number_of_states(const char *xml) {
    const char *p = strstr(xml, "<Derivatives>");
    const char *end = p ? strstr(p, "</Derivatives>") : NULL;
    size_t n = 0;
    CHECK(p && end);
    while ((p = strstr(p + 1, "<Unknown ")) && p < end) n++;
    return n;
}

/* ---- callbacks ---- */
static unsigned long messages;
static bool verbose;

/* Formats every message as a master's printf-style logger would (the FMU escapes '%'). */
static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    char text[2048];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message, args);
    va_end(args);
    CHECK(env == (void *)&messages);
    messages++;
    if (verbose) fprintf(stderr, "[%s %d %s] %s\n", name, (int)status, category, text);
}

static void logger3(void *env, fmi3Status status, const char *category, const char *message) {
    char text[2048];
    snprintf(text, sizeof text, "%s", message);
    CHECK(env == (void *)&messages);
    messages++;
    if (verbose) fprintf(stderr, "[fmi3 %d %s] %s\n", (int)status, category, text);
}

static const fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, &messages};

/* ---- what the runs share ---- */
static char guid[128], resources[PATH_MAX + 32];
static double tolerance, stop_time, step_size;
/* Outputs the runs read (and compare), an input they set. */
enum { X_A, X_C, THETA, F_C, N_OUT };
static const char *const OUT_NAMES[N_OUT] = {"airship.x", "cuboid.x", "cable.theta", "force.FC"};
static const char *const REF_COLUMNS[N_OUT] = {"x_A", "x_C", "theta", "F_C"};
/* The trajectory bounds of fmu/model/tests/reference.rs, relative to each column's peak. */
static const double REF_BOUND = 1e-8;
static fmi2ValueReference out_vr[N_OUT], in_fa_vr, accel_vr;
static size_t n_states;
static bool same_bits(const double *a, const double *b, size_t n) {
    return memcmp(a, b, n * sizeof *a) == 0;
}

static fmi2Component instantiate(fmi2Type type, const char *name) {
    fmi2Component c = fmi2Instantiate(name, type, guid, resources, &callbacks, 0, 1);
    CHECK(c != NULL);
    /* Every category on: each event is formatted by the logger. */
    OK2(fmi2SetDebugLogging(c, 1, 0, NULL));
    return c;
}

static void initialise(fmi2Component c) {
    OK2(fmi2SetupExperiment(c, 1, tolerance, 0.0, 1, stop_time));
    OK2(fmi2EnterInitializationMode(c));
    const fmi2Real fa = 0.0;
    OK2(fmi2SetReal(c, &in_fa_vr, 1, &fa));
    OK2(fmi2ExitInitializationMode(c));
}

/* One Co-Simulation lifecycle with every FMU-state function; returns the instance, not yet
 * freed. Values after a restored state must equal those after the state was taken, bit for
 * bit, so the state functions are checked, not only called. */
static fmi2Component cs_cycle(bool invalid_read) {
    fmi2Component c = instantiate(fmi2CoSimulation, "cycle");
    initialise(c);
    double t = 0.0;
    for (int k = 0; k < 3; k++, t += step_size) OK2(fmi2DoStep(c, t, step_size, 1));
    fmi2Real y[N_OUT], after[N_OUT], again[N_OUT];
    OK2(fmi2GetReal(c, out_vr, N_OUT, y));
    const fmi2Real fa = 1.0;
    OK2(fmi2SetReal(c, &in_fa_vr, 1, &fa));

    fmi2FMUstate s = NULL, restored = NULL;
    OK2(fmi2GetFMUstate(c, &s));
    CHECK(s != NULL);
    OK2(fmi2DoStep(c, t, step_size, 0));
    OK2(fmi2GetReal(c, out_vr, N_OUT, after));
    OK2(fmi2SetFMUstate(c, s));
    OK2(fmi2DoStep(c, t, step_size, 0));
    OK2(fmi2GetReal(c, out_vr, N_OUT, again));
    CHECK(same_bits(after, again, N_OUT));

    size_t size = 0;
    OK2(fmi2SerializedFMUstateSize(c, s, &size));
    CHECK(size > 0);
    fmi2Byte *bytes = malloc(size);
    CHECK(bytes != NULL);
    OK2(fmi2SerializeFMUstate(c, s, bytes, size));
    if (invalid_read) {
        /* Deliberate defect: one byte past the end of the buffer. */
        volatile fmi2Byte past = bytes[size];
        (void)past;
    }
    OK2(fmi2DeSerializeFMUstate(c, bytes, size, &restored));
    free(bytes);
    CHECK(restored != NULL);
    OK2(fmi2SetFMUstate(c, restored));
    OK2(fmi2DoStep(c, t, step_size, 0));
    OK2(fmi2GetReal(c, out_vr, N_OUT, again));
    CHECK(same_bits(after, again, N_OUT));
    OK2(fmi2FreeFMUstate(c, &s));
    OK2(fmi2FreeFMUstate(c, &restored));
    CHECK(s == NULL && restored == NULL);

    /* Reset: back to Instantiated, and the same start gives the same first steps. */
    OK2(fmi2Reset(c));
    initialise(c);
    t = 0.0;
    for (int k = 0; k < 3; k++, t += step_size) OK2(fmi2DoStep(c, t, step_size, 1));
    OK2(fmi2GetReal(c, out_vr, N_OUT, again));
    CHECK(same_bits(y, again, N_OUT));
    OK2(fmi2Terminate(c));
    return c;
}

/* One Model Exchange lifecycle: event iteration, explicit Euler steps through the derivatives,
 * an event, a directional derivative, a state. */
static void me_cycle(void) {
    fmi2Component c = instantiate(fmi2ModelExchange, "me");
    initialise(c);
    fmi2EventInfo info;
    do OK2(fmi2NewDiscreteStates(c, &info));
    while (info.newDiscreteStatesNeeded);
    OK2(fmi2EnterContinuousTimeMode(c));
    double x[64], dx[64], nominal[64];
    CHECK(n_states > 0 && n_states <= 64);
    OK2(fmi2GetContinuousStates(c, x, n_states));
    OK2(fmi2GetNominalsOfContinuousStates(c, nominal, n_states));
    OK2(fmi2GetEventIndicators(c, NULL, 0));
    double t = 0.0, h = 1e-3;
    for (int k = 0; k < 20; k++) {
        OK2(fmi2GetDerivatives(c, dx, n_states));
        for (size_t i = 0; i < n_states; i++) x[i] += h * dx[i];
        t += h;
        OK2(fmi2SetTime(c, t));
        OK2(fmi2SetContinuousStates(c, x, n_states));
        fmi2Boolean enter = 1, terminate = 1;
        OK2(fmi2CompletedIntegratorStep(c, 1, &enter, &terminate));
        CHECK(!terminate);
    }
    OK2(fmi2EnterEventMode(c));
    do OK2(fmi2NewDiscreteStates(c, &info));
    while (info.newDiscreteStatesNeeded);
    OK2(fmi2EnterContinuousTimeMode(c));
    /* d(airship.a)/d(airship.x): one known, one unknown (both by name). */
    fmi2ValueReference known = out_vr[X_A], unknown = accel_vr;
    fmi2Real seed = 1.0, dd = NAN;
    OK2(fmi2GetDirectionalDerivative(c, &unknown, 1, &known, 1, &seed, &dd));
    CHECK(isfinite(dd));
    fmi2FMUstate s = NULL;
    OK2(fmi2GetFMUstate(c, &s));
    OK2(fmi2SetFMUstate(c, s));
    OK2(fmi2FreeFMUstate(c, &s));
    OK2(fmi2Terminate(c));
    fmi2FreeInstance(c);
}

/* One FMI 3.0 Co-Simulation lifecycle through the fmi3 symbols of the same binary. Returns
 * airship.x after the steps, which must equal the FMI 2.0 run's (same model, same steps). */
static double fmi3_cycle(const char *dir, int steps) {
    char path[PATH_MAX + 32], token[128], res[PATH_MAX + 32];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    required_attribute(strstr(xml, "<fmiModelDescription"), "instantiationToken", token,
                       sizeof token);
    fmi3ValueReference x_a = vr_of(xml, "airship.x"), fa = vr_of(xml, "in.FA");
    free(xml);
    /* FMI 3.0 gives the resources as a path with a trailing separator, not a URI. */
    char real[PATH_MAX];
    CHECK(realpath(dir, real) != NULL);
    snprintf(res, sizeof res, "%s/resources/", real);
    fmi3Instance c = fmi3InstantiateCoSimulation("fmi3", token, res, 0, 1, 0, 0, NULL, 0,
                                                 &messages, logger3, NULL);
    CHECK(c != NULL);
    OK3(fmi3EnterInitializationMode(c, 1, tolerance, 0.0, 1, stop_time));
    const double zero = 0.0;
    OK3(fmi3SetFloat64(c, &fa, 1, &zero, 1));
    OK3(fmi3ExitInitializationMode(c));
    double t = 0.0, last = -1.0, y = NAN, after = NAN, again = NAN;
    bool event = 1, terminate = 1, early = 1;
    for (int k = 0; k < steps; k++, t += step_size) {
        OK3(fmi3DoStep(c, t, step_size, 1, &event, &terminate, &early, &last));
        CHECK(!terminate && !early && last == t + step_size);
    }
    OK3(fmi3GetFloat64(c, &x_a, 1, &y, 1));
    fmi3FMUState s = NULL, restored = NULL;
    OK3(fmi3GetFMUState(c, &s));
    OK3(fmi3DoStep(c, t, step_size, 0, &event, &terminate, &early, &last));
    OK3(fmi3GetFloat64(c, &x_a, 1, &after, 1));
    size_t size = 0;
    OK3(fmi3SerializedFMUStateSize(c, s, &size));
    fmi3Byte *bytes = malloc(size);
    CHECK(bytes != NULL);
    OK3(fmi3SerializeFMUState(c, s, bytes, size));
    OK3(fmi3DeserializeFMUState(c, bytes, size, &restored));
    free(bytes);
    OK3(fmi3SetFMUState(c, restored));
    OK3(fmi3DoStep(c, t, step_size, 0, &event, &terminate, &early, &last));
    OK3(fmi3GetFloat64(c, &x_a, 1, &again, 1));
    CHECK(same_bits(&after, &again, 1));
    OK3(fmi3FreeFMUState(c, &s));
    OK3(fmi3FreeFMUState(c, &restored));
    CHECK(s == NULL && restored == NULL);
    OK3(fmi3Reset(c));
    OK3(fmi3EnterInitializationMode(c, 1, tolerance, 0.0, 1, stop_time));
    OK3(fmi3ExitInitializationMode(c));
    OK3(fmi3Terminate(c));
    fmi3FreeInstance(c);
    return y;
}

/* The default experiment (100 s, 10 ms steps): prints the outputs every 10 s in exact hex and
 * checks them against the reference trajectory when one is given. */
static int scenario(const char *reference) {
    double ref[16][1 + N_OUT], peak[N_OUT] = {0};
    int n_ref = 0;
    if (reference) {
        char *csv = read_file(reference), *line = strtok(csv, "\n");
        int col[N_OUT], n_cols = 0;
        for (int j = 0; j < N_OUT; j++) col[j] = -1;
        /* The header names the columns; the values are looked up by name. */
        char *save, *h = strtok_r(line, ",", &save);
        for (int i = 0; h; i++, h = strtok_r(NULL, ",", &save)) {
            for (int j = 0; j < N_OUT; j++)
                if (strcmp(h, REF_COLUMNS[j]) == 0) col[j] = i;
            n_cols = i + 1;
        }
        for (int j = 0; j < N_OUT; j++) CHECK(col[j] >= 0);
        while ((line = strtok(NULL, "\n"))) {
            double v[64];
            char *end = line;
            CHECK(n_cols <= 64);
            for (int i = 0; i < n_cols; i++) {
                v[i] = strtod(end, &end);
                if (*end == ',') end++;
            }
            for (int j = 0; j < N_OUT; j++) peak[j] = fmax(peak[j], fabs(v[col[j]]));
            /* Rows at whole multiples of 10 s (the CSV has one every 0.1 s). */
            double k = round(v[0] / 10.0);
            if (k >= 1 && fabs(v[0] - 10.0 * k) < 1e-9) {
                CHECK(n_ref < 16);
                ref[n_ref][0] = v[0];
                for (int j = 0; j < N_OUT; j++) ref[n_ref][1 + j] = v[col[j]];
                n_ref++;
            }
        }
        free(csv);
        CHECK(n_ref == 10);
    }
    fmi2Component c = instantiate(fmi2CoSimulation, "scenario");
    initialise(c);
    long steps = lround(stop_time / step_size), every = lround(10.0 / step_size);
    double worst = 0.0;
    int row = 0, printed = 0;
    for (long k = 0; k < steps; k++) {
        OK2(fmi2DoStep(c, (double)k * step_size, step_size, 1));
        if ((k + 1) % every) continue;
        double t = (double)(k + 1) * step_size, y[N_OUT];
        OK2(fmi2GetReal(c, out_vr, N_OUT, y));
        printf("scenario t=%g", t);
        for (int j = 0; j < N_OUT; j++) printf(" %s=%a", OUT_NAMES[j], y[j]);
        printf("\n");
        printed++;
        if (reference) {
            CHECK(row < n_ref && fabs(ref[row][0] - t) < 1e-9);
            for (int j = 0; j < N_OUT; j++) {
                double err = fabs(y[j] - ref[row][1 + j]) / peak[j];
                worst = fmax(worst, err);
                if (err > REF_BOUND) {
                    fprintf(stderr, "host: %s at %g s: %.17g, reference %.17g (%.2e of its peak)\n",
                            OUT_NAMES[j], t, y[j], ref[row][1 + j], err);
                    exit(1);
                }
            }
            row++;
        }
    }
    OK2(fmi2Terminate(c));
    fmi2FreeInstance(c);
    if (reference) {
        CHECK(row == n_ref);
        fprintf(stderr, "host: scenario within %.1e of the reference's peaks (bound %.0e)\n",
                worst, REF_BOUND);
    }
    return printed;
}

/* Calls with handles that are not live: each must be refused with fmi2Error (and, under
 * valgrind, without reading freed or foreign memory). */
static void stale_handles(void) {
    fmi2Component c = instantiate(fmi2CoSimulation, "stale");
    initialise(c);
    fmi2FMUstate s = NULL, kept;
    OK2(fmi2GetFMUstate(c, &s));
    kept = s;
    OK2(fmi2FreeFMUstate(c, &s));
    CHECK(fmi2SetFMUstate(c, kept) == fmi2Error);
    CHECK(fmi2FreeFMUstate(c, &kept) == fmi2Error);
    size_t size;
    CHECK(fmi2SerializedFMUstateSize(c, kept, &size) == fmi2Error);
    /* Memory that was never an instance or a state: zeros, and bytes of a pattern. */
    static uint64_t never[64];
    memset(never, 0xa5, sizeof never);
    CHECK(fmi2DoStep((fmi2Component)never, 0.0, step_size, 1) == fmi2Error);
    CHECK(fmi2SetFMUstate(c, (fmi2FMUstate)never) == fmi2Error);
    OK2(fmi2Terminate(c));
    fmi2FreeInstance(c);
    /* The freed instance: every call refused, a second free ignored. */
    fmi2Real y;
    CHECK(fmi2DoStep(c, 0.0, step_size, 1) == fmi2Error);
    CHECK(fmi2GetReal(c, out_vr, 1, &y) == fmi2Error);
    CHECK(fmi2Terminate(c) == fmi2Error);
    fmi2FreeInstance(c);
    /* A new instance that may reuse the freed address: the old handle still refused. */
    fmi2Component d = instantiate(fmi2CoSimulation, "reuse");
    initialise(d);
    fprintf(stderr, "host: the new instance %s the freed address\n",
            d == c ? "reuses" : "does not reuse");
    /* d would take this step (it is initialised): a stale handle acting on it fails here. */
    CHECK(fmi2DoStep(c, 0.0, step_size, 1) == fmi2Error);
    OK2(fmi2DoStep(d, 0.0, step_size, 1));
    OK2(fmi2Terminate(d));
    fmi2FreeInstance(d);
}

static void load(const char *path) {
    lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "host: dlopen %s: %s\n", path, dlerror());
        exit(1);
    }
    LOAD(fmi2Instantiate); LOAD(fmi2FreeInstance); LOAD(fmi2SetDebugLogging);
    LOAD(fmi2SetupExperiment); LOAD(fmi2EnterInitializationMode);
    LOAD(fmi2ExitInitializationMode); LOAD(fmi2Terminate); LOAD(fmi2Reset); LOAD(fmi2GetReal);
    LOAD(fmi2SetReal); LOAD(fmi2GetFMUstate); LOAD(fmi2SetFMUstate); LOAD(fmi2FreeFMUstate);
    LOAD(fmi2SerializedFMUstateSize); LOAD(fmi2SerializeFMUstate);
    LOAD(fmi2DeSerializeFMUstate); LOAD(fmi2DoStep); LOAD(fmi2EnterEventMode);
    LOAD(fmi2NewDiscreteStates); LOAD(fmi2EnterContinuousTimeMode);
    LOAD(fmi2CompletedIntegratorStep); LOAD(fmi2SetTime); LOAD(fmi2SetContinuousStates);
    LOAD(fmi2GetDerivatives); LOAD(fmi2GetEventIndicators); LOAD(fmi2GetContinuousStates);
    LOAD(fmi2GetNominalsOfContinuousStates); LOAD(fmi2GetDirectionalDerivative);
    LOAD(fmi3InstantiateCoSimulation); LOAD(fmi3FreeInstance);
    LOAD(fmi3EnterInitializationMode); LOAD(fmi3ExitInitializationMode); LOAD(fmi3DoStep);
    LOAD(fmi3GetFloat64); LOAD(fmi3SetFloat64); LOAD(fmi3GetFMUState); LOAD(fmi3SetFMUState);
    LOAD(fmi3FreeFMUState); LOAD(fmi3SerializedFMUStateSize); LOAD(fmi3SerializeFMUState);
    LOAD(fmi3DeserializeFMUState); LOAD(fmi3Reset); LOAD(fmi3Terminate);
}

static void usage(void) {
    fprintf(stderr, "usage: host FMU_DIR [--fmi3 FMI3_DIR] [--reference CSV] [--cycles N] "
                    "[--keep-loaded] [--reloads N] [--stale-handles] [--leak-one-instance] "
                    "[--leak-host-buffer] [--invalid-read] [--verbose]\n");
    exit(2);
}

/* Where --leak-host-buffer drops its block (global and volatile: the store cannot be removed). */
void *volatile leak_sink;

int main(int argc, char **argv) {
    const char *dir = NULL, *dir3 = NULL, *reference = NULL;
    long cycles = 1000, reloads = 0;
    bool stale = false, leak = false, invalid_read = false, keep_loaded = false;
    bool leak_buffer = false;
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--fmi3") && i + 1 < argc) dir3 = argv[++i];
        else if (!strcmp(argv[i], "--reference") && i + 1 < argc) reference = argv[++i];
        else if (!strcmp(argv[i], "--cycles") && i + 1 < argc) cycles = atol(argv[++i]);
        else if (!strcmp(argv[i], "--reloads") && i + 1 < argc) reloads = atol(argv[++i]);
        else if (!strcmp(argv[i], "--stale-handles")) stale = true;
        else if (!strcmp(argv[i], "--leak-one-instance")) leak = true;
        else if (!strcmp(argv[i], "--invalid-read")) invalid_read = true;
        else if (!strcmp(argv[i], "--leak-host-buffer")) leak_buffer = true;
        else if (!strcmp(argv[i], "--verbose")) verbose = true;
        else if (!strcmp(argv[i], "--keep-loaded")) keep_loaded = true;
        else if (argv[i][0] != '-' && !dir) dir = argv[i];
        else usage();
    }
    if (!dir) usage();

    char path[PATH_MAX + 256], id[128], text[64];
    snprintf(path, sizeof path, "%s/modelDescription.xml", dir);
    char *xml = read_file(path);
    const char *root = strstr(xml, "<fmiModelDescription");
    required_attribute(root, "guid", guid, sizeof guid);
    required_attribute(strstr(xml, "<CoSimulation"), "modelIdentifier", id, sizeof id);
    const char *experiment = strstr(xml, "<DefaultExperiment");
    required_attribute(experiment, "tolerance", text, sizeof text);
    tolerance = strtod(text, NULL);
    required_attribute(experiment, "stopTime", text, sizeof text);
    stop_time = strtod(text, NULL);
    required_attribute(experiment, "stepSize", text, sizeof text);
    step_size = strtod(text, NULL);
    for (int j = 0; j < N_OUT; j++) out_vr[j] = vr_of(xml, OUT_NAMES[j]);
    in_fa_vr = vr_of(xml, "in.FA");
    accel_vr = vr_of(xml, "airship.a");
    n_states = number_of_states(xml);
    free(xml);

    char real[PATH_MAX];
    CHECK(realpath(dir, real) != NULL);
    snprintf(resources, sizeof resources, "file://%s/resources", real);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", real, id);
    /* --reloads N: load, one cycle, unload, N times, as a master that loads the FMU per run
     * (fmpy's simulate_fmu does); before the main run, so that --keep-loaded keeps only it. */
    for (long i = 0; i < reloads; i++) {
        load(path);
        fmi2FreeInstance(cs_cycle(false));
        CHECK(dlclose(lib) == 0);
    }
    if (reloads) fprintf(stderr, "host: %ld loads and unloads\n", reloads);
    load(path);

    for (long i = 0; i < cycles; i++) {
        fmi2Component c = cs_cycle(invalid_read && i == 0);
        /* --leak-one-instance: the first instance is never freed (nor its memory). */
        if (!(leak && i == 0)) fmi2FreeInstance(c);
    }
    fprintf(stderr, "host: %ld Co-Simulation cycles\n", cycles);
    if (leak_buffer) {
        /* --leak-host-buffer: 4096 bytes whose only pointer is overwritten (a volatile store, so
         * the compiler keeps the allocation): definitely lost. */
        leak_sink = malloc(4096);
        leak_sink = NULL;
    }
    me_cycle();
    fprintf(stderr, "host: Model Exchange cycle\n");
    if (dir3) {
        /* Eight steps: as many as a Co-Simulation cycle makes before its state is taken. */
        fmi2Component c = instantiate(fmi2CoSimulation, "fmi2-twin");
        initialise(c);
        for (int k = 0; k < 3; k++) OK2(fmi2DoStep(c, k * step_size, step_size, 1));
        double y2;
        OK2(fmi2GetReal(c, &out_vr[X_A], 1, &y2));
        OK2(fmi2Terminate(c));
        fmi2FreeInstance(c);
        double y3 = fmi3_cycle(dir3, 3);
        CHECK(same_bits(&y2, &y3, 1));
        fprintf(stderr, "host: FMI 3.0 cycle (airship.x after 3 steps %a, as FMI 2.0's)\n", y3);
    }
    if (stale) {
        stale_handles();
        fprintf(stderr, "host: stale handles refused\n");
    }
    int rows = scenario(reference);
    fprintf(stderr, "host: scenario %d rows, %lu log messages formatted\n", rows, messages);
    /* Unloading runs the FMU's destructor, which frees its tables; --keep-loaded skips it. */
    if (!keep_loaded) CHECK(dlclose(lib) == 0);
    return 0;
}
