/* C-level fuzz of one turtle-cosim FMU (issue 12), built with the model's own sources under
 * -fsanitize=address,undefined (tests/test_fmu_fuzz.py builds and runs it; `make fuzz` longer).
 *
 * Each round: instantiate, set random parameters (NaN, +-inf, huge, tiny, negative, zero, the
 * variable's limits and just past them, random doubles and the default scaled), enter and exit
 * initialization with random inputs, then random steps: random inputs through fmi2SetReal, random
 * step sizes and communication points through fmi2DoStep, outputs read with fmi2GetReal; FMU states
 * taken, restored, serialized and deserialized (also from random bytes); reset; free.
 *
 * Checked: no crash and no sanitizer report (the process would abort); every call returns a valid
 * status; every fmi2Error / fmi2Fatal comes with an error message through the logger; after fmi2OK
 * of a step, every output is finite. Prints one summary line; exit 0 only if every check held.
 *
 *     fmu_fuzz SEED ROUNDS STEPS
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmu_framework.h"

static long n_calls, n_rejected, n_bad_status, n_silent_errors, n_nonfinite, n_errors_logged;
static long n_ok_steps;
static long errors_before;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    (void)env; (void)name; (void)category;
    if (status >= fmi2Error && message && message[0]) n_errors_logged++;
}

static uint64_t rng_state;
static uint64_t next_u64(void) {  /* xorshift64* */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ULL;
}
static double uniform(void) { return (next_u64() >> 11) * (1.0 / 9007199254740992.0); }
static int below(int n) { return (int)(next_u64() % (uint64_t)n); }

/* A random double: mostly hostile, sometimes near a sane value (so runs get past initialization). */
static double value_for(const VarInfo *v, double sane) {
    uint64_t bits;
    double x;
    switch (below(16)) {
    case 0: return NAN;
    case 1: return INFINITY;
    case 2: return -INFINITY;
    case 3: return below(2) ? DBL_MAX : -DBL_MAX;
    case 4: return below(2) ? DBL_MIN : -DBL_MIN;
    case 5: return below(2) ? 4.9e-324 : -0.0;
    case 6: return (below(2) ? 1 : -1) * pow(10.0, below(600) - 300);
    case 7: return 0.0;
    case 8: return isfinite(v->min) ? v->min : -1.0;
    case 9: return isfinite(v->min) ? nextafter(v->min, -INFINITY) : -1e6;
    case 10: return v->has_max ? nextafter(v->max, INFINITY) : 1e6;
    case 11: bits = next_u64(); memcpy(&x, &bits, sizeof x); return x;   /* any bit pattern */
    case 12: return (uniform() * 2 - 1) * 1e3;
    default: return sane * (0.5 + uniform());                           /* near the default */
    }
}

/* A step size: mostly 1 ms, else hostile, but never a valid long step: up to 1e9 internal steps are
 * a legal request (at 20 per ms, a step of up to 5e4 s), slow but not wrong. */
static double step_size(const VarInfo *v) {
    double h = value_for(v, 1e-3);
    return (h > 0.05 && h < 1e7) ? 1e-3 : h;
}

#define CALL(expr, what)                                                                     \
    do {                                                                                     \
        errors_before = n_errors_logged;                                                     \
        fmi2Status s_ = (expr);                                                              \
        n_calls++;                                                                           \
        if (s_ < fmi2OK || s_ > fmi2Pending) {                                               \
            n_bad_status++;                                                                  \
            fprintf(stderr, "invalid status %d from %s\n", (int)s_, what);                   \
        } else if (s_ >= fmi2Error) {                                                        \
            n_rejected++;                                                                    \
            if (n_errors_logged == errors_before) {                                          \
                n_silent_errors++;                                                           \
                fprintf(stderr, "%s returned %d without an error message\n", what, (int)s_); \
            }                                                                                \
        }                                                                                    \
        status = s_;                                                                         \
    } while (0)

int main(int argc, char **argv) {
    unsigned long seed = argc > 1 ? strtoul(argv[1], NULL, 10) : 1;
    long rounds = argc > 2 ? strtol(argv[2], NULL, 10) : 100;
    long steps = argc > 3 ? strtol(argv[3], NULL, 10) : 20;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    size_t n = MODEL_N_VARIABLES;
    fmi2ValueReference *vrs = malloc(n * sizeof *vrs);
    double *vals = malloc(n * sizeof *vals), *defaults = calloc(n, sizeof *defaults);
    size_t n_out = 0, n_in = 0, n_par = 0;
    fmi2ValueReference out[64], in[64], par[64];
    fmi2Status status;
    rng_state = 0x9E3779B97F4A7C15ULL ^ (seed * 0xBF58476D1CE4E5B9ULL) ^ 1;

    for (size_t i = 0; i < n; i++) {
        if (MODEL_VARIABLES[i].type != VAR_REAL) continue;
        if (MODEL_VARIABLES[i].kind == VAR_OUTPUT && n_out < 64) out[n_out++] = (fmi2ValueReference)i;
        if (MODEL_VARIABLES[i].kind == VAR_INPUT && n_in < 64) in[n_in++] = (fmi2ValueReference)i;
        if (MODEL_VARIABLES[i].kind == VAR_PARAMETER && n_par < 64) par[n_par++] = (fmi2ValueReference)i;
    }
    {   /* the defaults, from an instance as built */
        fmi2Component c = fmi2Instantiate("defaults", fmi2CoSimulation, MODEL_GUID, "", &cb, fmi2False, fmi2False);
        if (!c) { fprintf(stderr, "cannot instantiate\n"); return 2; }
        for (size_t i = 0; i < n; i++) {
            vrs[0] = (fmi2ValueReference)i;
            if (MODEL_VARIABLES[i].type == VAR_REAL) fmi2GetReal(c, vrs, 1, &defaults[i]);
        }
        fmi2FreeInstance(c);
    }

    for (long r = 0; r < rounds; r++) {
        int hostile = below(3) == 0;   /* else only a few values are hostile, so steps happen */
        fmi2Component c = NULL;
        /* a wrong GUID or no logger must be refused without a crash */
        if (below(20) == 0) {
            c = fmi2Instantiate("bad", fmi2CoSimulation, "{not-the-guid}", "", &cb, fmi2False, fmi2False);
            n_calls++;
            if (c) { fprintf(stderr, "wrong GUID accepted\n"); n_bad_status++; fmi2FreeInstance(c); }
        }
        c = fmi2Instantiate("fuzz", fmi2CoSimulation, MODEL_GUID, "", &cb, fmi2False, (fmi2Boolean)below(2));
        n_calls++;
        if (!c) { fprintf(stderr, "instantiate failed\n"); return 2; }
        CALL(fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");

        /* parameters: one by one, a random subset */
        for (size_t j = 0; j < n_par; j++) {
            if (below(hostile ? 2 : 8)) continue;
            double x = value_for(&MODEL_VARIABLES[par[j]], defaults[par[j]]);
            CALL(fmi2SetReal(c, &par[j], 1, &x), "fmi2SetReal(parameter)");
        }
        if (below(10) == 0) {   /* an unknown value reference and a huge nvr with it */
            fmi2ValueReference bad = (fmi2ValueReference)(n + below(1000));
            double x = 1.0;
            CALL(fmi2SetReal(c, &bad, 1, &x), "fmi2SetReal(unknown vr)");
        }
        CALL(fmi2EnterInitializationMode(c), "fmi2EnterInitializationMode");
        for (size_t j = 0; j < n_in; j++) vals[j] = below(hostile ? 2 : 6) ? defaults[in[j]] : value_for(&MODEL_VARIABLES[in[j]], 1.0);
        CALL(fmi2SetReal(c, in, n_in, vals), "fmi2SetReal(inputs, init)");
        CALL(fmi2ExitInitializationMode(c), "fmi2ExitInitializationMode");
        if (status == fmi2OK) {
            CALL(fmi2GetReal(c, out, n_out, vals), "fmi2GetReal(initial outputs)");
            for (size_t j = 0; status == fmi2OK && j < n_out; j++)
                if (!isfinite(vals[j])) {
                    n_nonfinite++;
                    fprintf(stderr, "round %ld: initial output %s = %g after fmi2OK\n", r,
                            MODEL_VARIABLES[out[j]].name, vals[j]);
                    break;
                }
        }

        double t = 0.0;
        fmi2FMUstate st = NULL;
        for (long k = 0; k < steps; k++) {
            for (size_t j = 0; j < n_in; j++) {
                double sane = MODEL_VARIABLES[in[j]].min > 0 ? defaults[in[j]] : (uniform() * 2 - 1) * 10;
                vals[j] = below(hostile ? 3 : 30) ? sane : value_for(&MODEL_VARIABLES[in[j]], sane);
            }
            CALL(fmi2SetReal(c, in, n_in, vals), "fmi2SetReal(inputs)");
            double h = below(hostile ? 4 : 40) ? 1e-3 : step_size(&MODEL_VARIABLES[0]);
            double tc = below(hostile ? 8 : 80) ? t : value_for(&MODEL_VARIABLES[0], t);
            CALL(fmi2DoStep(c, tc, h, fmi2True), "fmi2DoStep");
            if (status == fmi2OK) {
                t += h;
                n_ok_steps++;
                CALL(fmi2GetReal(c, out, n_out, vals), "fmi2GetReal(outputs)");
                if (status == fmi2OK)
                    for (size_t j = 0; j < n_out; j++)
                        if (!isfinite(vals[j])) {
                            n_nonfinite++;
                            fprintf(stderr, "round %ld step %ld: output %s = %g after fmi2OK\n", r, k,
                                    MODEL_VARIABLES[out[j]].name, vals[j]);
                            break;
                        }
            }
            switch (below(12)) {   /* FMU states now and then */
            case 0:
                if (!st) CALL(fmi2GetFMUstate(c, &st), "fmi2GetFMUstate");
                break;
            case 1:
                if (st) CALL(fmi2SetFMUstate(c, st), "fmi2SetFMUstate");
                break;
            case 2: {
                size_t size = 0;
                if (!st) break;
                CALL(fmi2SerializedFMUstateSize(c, st, &size), "fmi2SerializedFMUstateSize");
                if (status != fmi2OK || size == 0 || size > (1u << 20)) break;
                fmi2Byte *buf = malloc(size);
                CALL(fmi2SerializeFMUstate(c, st, buf, size), "fmi2SerializeFMUstate");
                if (below(2)) buf[below((int)size)] ^= (fmi2Byte)(1 + below(255));   /* corrupt a byte */
                fmi2FMUstate st2 = NULL;
                CALL(fmi2DeSerializeFMUstate(c, buf, below(4) ? size : (size_t)below((int)size + 8), &st2),
                     "fmi2DeSerializeFMUstate");
                if (st2) CALL(fmi2FreeFMUstate(c, &st2), "fmi2FreeFMUstate");
                free(buf);
                break;
            }
            case 3: {
                fmi2Byte junk[64];
                fmi2FMUstate st3 = NULL;
                for (int b = 0; b < 64; b++) junk[b] = (fmi2Byte)below(256);
                CALL(fmi2DeSerializeFMUstate(c, junk, (size_t)below(65), &st3), "fmi2DeSerializeFMUstate(junk)");
                if (st3) CALL(fmi2FreeFMUstate(c, &st3), "fmi2FreeFMUstate");
                break;
            }
            default:
                break;
            }
        }
        if (st) fmi2FreeFMUstate(c, &st);
        if (below(4) == 0) CALL(fmi2Reset(c), "fmi2Reset");
        fmi2Terminate(c);
        fmi2FreeInstance(c);
    }
    printf("%s: rounds %ld calls %ld rejected %ld ok_steps %ld silent_errors %ld bad_status %ld "
           "nonfinite_outputs %ld\n", MODEL_IDENTIFIER, rounds, n_calls, n_rejected, n_ok_steps,
           n_silent_errors, n_bad_status, n_nonfinite);
    free(vrs); free(vals); free(defaults);
    return (n_silent_errors || n_bad_status || n_nonfinite) ? 1 : 0;
}
