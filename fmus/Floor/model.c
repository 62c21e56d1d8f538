/* Floor: y = u and nothing else, so a step through fmpy costs only the FMI calls (benchmark floor). */
#include <math.h>
#include <stddef.h>

#include "fmu_framework.h"

const VarInfo MODEL_VARIABLES[] = {
    [VR_u] = {"u", VAR_REAL, VAR_INPUT, offsetof(ModelData, u), -INFINITY, 0},
    [VR_y] = {"y", VAR_REAL, VAR_OUTPUT, offsetof(ModelData, y), -INFINITY, 0},
};
const size_t MODEL_N_VARIABLES = N_VARIABLES;

void model_set_defaults(ModelData *d) {
    d->u = 0.0;
    d->y = 0.0;
}

int model_check_parameters(ModelInstance *comp) {
    (void)comp;
    return 0;
}

void model_initialize(ModelData *d) { (void)d; }

int model_do_step(ModelInstance *comp, double h) {
    (void)comp;
    (void)h;
    return 0;
}

void model_calculate_values(ModelData *d) { d->y = d->u; }
