/* Shared FMI 2.0 co-simulation framework of the turtle-cosim FMUs.
 *
 * Written for this project in the style of the Modelica Association's Reference FMUs: this framework
 * implements the FMI 2.0 API (state machine, argument and status checks, logging, variable access
 * through a table, get/set/serialize FMU state); each model supplies a `config.h` (MODEL_IDENTIFIER,
 * MODEL_GUID, the ModelData struct) and a `model.c` with its variable table and the hooks below.
 *
 * Rules the models rely on:
 * - all state lives in ModelInstance.data (plain values, no pointers), so an FMU state is a struct copy;
 * - value reference == index into the model's variable table == order of the modelDescription.xml;
 * - every error goes through fmu_log_error() and the call returns fmi2Error; the process never aborts.
 */
#ifndef FMU_FRAMEWORK_H
#define FMU_FRAMEWORK_H

#include <stddef.h>
#include "fmi2Functions.h"
#include "config.h"

typedef enum { VAR_REAL, VAR_INTEGER } VarType;

/* What may be set, and when (FMI 2.0 spec, table of section 4.2.4). */
typedef enum {
    VAR_PARAMETER, /* fixed parameter: settable before fmi2ExitInitializationMode */
    VAR_INPUT,     /* continuous input: settable in any mode except Terminated / Error */
    VAR_OUTPUT     /* calculated: read only */
} VarKind;

typedef struct {
    const char *name;
    VarType type;
    VarKind kind;
    size_t offset;    /* offsetof(ModelData, field) */
    double min;       /* smallest admissible value (checked on set), -INFINITY if none */
    int min_exclusive; /* 1: value must be > min, 0: value must be >= min */
    int has_max;      /* 1: value must be <= max (left out of a table entry, it is 0: no maximum) */
    double max;
} VarInfo;

typedef enum {
    STATE_INSTANTIATED,
    STATE_INITIALIZATION,
    STATE_STEP_COMPLETE,
    STATE_TERMINATED,
    STATE_ERROR
} FmuState;

typedef struct {
    char *instanceName;
    fmi2CallbackFunctions callbacks;
    int loggingOn;
    FmuState state;
    double time;      /* communication point reached by the last fmi2DoStep (or the start time) */
    int dirty;        /* outputs must be recalculated before the next get */
    ModelData data;
} ModelInstance;

/* The model's variable table (defined in model.c) and its length. */
extern const VarInfo MODEL_VARIABLES[];
extern const size_t MODEL_N_VARIABLES;

/* Hooks each model implements. */
void model_set_defaults(ModelData *d);            /* start values of everything (also on fmi2Reset) */
int model_check_parameters(ModelInstance *comp);  /* cross-checks at exit of initialization; 0 = ok */
void model_initialize(ModelData *d);              /* initial state from the parameters */
int model_do_step(ModelInstance *comp, double h); /* advance by h > 0; 0 = ok, else logged error */
void model_calculate_values(ModelData *d);        /* outputs from state and inputs */

/* Logging, usable by models. Messages are formatted here, so the importer gets a plain string. */
void fmu_log_error(ModelInstance *comp, const char *fmt, ...);
void fmu_log_warning(ModelInstance *comp, const char *fmt, ...);

#endif
