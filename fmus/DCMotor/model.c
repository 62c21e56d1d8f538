/* DCMotor: one wheel drive of the Turtle, a brushed DC motor + gearhead + amplifier (design.md 4).
 *
 * Defaults: Maxon RE 40 150 W 24 V, order no. 148867 (R 0.299 ohm, L 0.082 mH, k_t 30.2 mN m/A, rotor
 * inertia 142 g cm^2, no-load current 137 mA, no-load speed 7590 rpm, stall torque 2420 mN m), Maxon
 * planetary gearhead 12:1 with 81 % efficiency, amplifier saturating at U_max = 24 V and limiting the
 * current to I_max = 15 A (the peak output current of Maxon's ESCON 50/5, the servo controller sized
 * for this motor; the report does not name the amplifier, so this is an assumption).
 *
 * Physics (w_m = gear_ratio * w_wheel is the motor speed, held constant over a step: w_wheel is the
 * plant's output and a co-simulation input is zero-order hold):
 *   L di/dt = U - R i - k_t w_m           armature; back-EMF constant = k_t in SI units
 *   U = clamp(U_cmd, -U_max, U_max)        amplifier voltage saturation
 *   |i| <= I_max                           amplifier current limit: when the current would exceed it,
 *                                          the amplifier lowers its voltage to hold i = +-I_max
 *   tau_m = k_t i - tau_coul tanh(w_m / w_coul) - b_visc w_m      motor friction (regularised Coulomb
 *                                          + viscous; both always dissipate)
 *   tau_wheel = N eta tau_m   if tau_m w_m >= 0 (motoring: the gear passes eta of the power)
 *             = N tau_m / eta otherwise  (braking: the wheel supplies 1/eta of what reaches the motor)
 *   so the gear dissipates (1 - eta) of the power in both power-flow directions.
 * The rotor inertia is NOT integrated here: the plant's wheel inertia J_wheel includes
 * gear_ratio^2 * J_rotor, so it is counted exactly once (J_rotor is kept as documentation of that).
 * Defaults for friction: the no-load current 0.137 A means k_t * 0.137 = 4.14 mN m of friction at the
 * no-load speed (794.8 rad/s); half is taken as Coulomb (2.07 mN m), half as viscous (2.6e-6 N m s/rad)
 * (an assumption: the datasheet does not separate them).
 *
 * Integration: with U and w_m constant over the step the current has the exact solution
 *   i(s) = i_ss + (i0 - i_ss) exp(-s R / L),  i_ss = (U - k_t w_m) / R,
 * clipped at the current limit (the crossing time is solved exactly). The outputs tau_wheel and P_elec
 * are the exact means over the step, so the energy drawn over any sequence of steps does not depend
 * on how they are split, and L/R = 0.27 ms < 1 ms needs no sub-stepping. `i` is the current at the end
 * of the step. Outputs after a step depend on the step's inputs only (no direct feedthrough), except
 * w_motor = N w_wheel.
 */
#include <math.h>
#include <stddef.h>

#include "fmu_framework.h"

#define P(field, min, excl) VAR_REAL, VAR_PARAMETER, offsetof(ModelData, field), min, excl
#define IN(field) VAR_REAL, VAR_INPUT, offsetof(ModelData, field), -INFINITY, 0
#define OUT(field) VAR_REAL, VAR_OUTPUT, offsetof(ModelData, field), -INFINITY, 0

const VarInfo MODEL_VARIABLES[] = {
    [VR_R] = {"R", P(R, 0.0, 1)},
    [VR_L] = {"L", P(L, 0.0, 1)},
    [VR_k_t] = {"k_t", P(k_t, 0.0, 1)},
    [VR_J_rotor] = {"J_rotor", P(J_rotor, 0.0, 0)},
    [VR_gear_ratio] = {"gear_ratio", P(gear_ratio, 0.0, 1)},
    [VR_gear_efficiency] = {"gear_efficiency", P(gear_efficiency, 0.0, 1), 1, 1.0},
    [VR_U_max] = {"U_max", P(U_max, 0.0, 1)},
    [VR_I_max] = {"I_max", P(I_max, 0.0, 1)},
    [VR_b_visc] = {"b_visc", P(b_visc, 0.0, 0)},
    [VR_tau_coul] = {"tau_coul", P(tau_coul, 0.0, 0)},
    [VR_w_coul] = {"w_coul", P(w_coul, 0.0, 1)},
    [VR_U_cmd] = {"U_cmd", IN(U_cmd)},
    [VR_w_wheel] = {"w_wheel", IN(w_wheel)},
    [VR_tau_wheel] = {"tau_wheel", OUT(tau_wheel)},
    [VR_i] = {"i", OUT(i)},
    [VR_w_motor] = {"w_motor", OUT(w_motor)},
    [VR_P_elec] = {"P_elec", OUT(P_elec)},
};
const size_t MODEL_N_VARIABLES = N_VARIABLES;

void model_set_defaults(ModelData *d) {
    d->R = 0.299;
    d->L = 0.082e-3;
    d->k_t = 30.2e-3;
    d->J_rotor = 1.42e-5;
    d->gear_ratio = 12.0;
    d->gear_efficiency = 0.81;
    d->U_max = 24.0;
    d->I_max = 15.0;
    d->b_visc = 2.6e-6;
    d->tau_coul = 2.07e-3;
    d->w_coul = 1.0;
    d->U_cmd = 0.0;
    d->w_wheel = 0.0;
    d->i = 0.0;
    d->tau_wheel = 0.0;
    d->w_motor = 0.0;
    d->P_elec = 0.0;
}

int model_check_parameters(ModelInstance *comp) {
    (void)comp; /* no cross-checks: each parameter's range (gear_efficiency in (0, 1]) is checked on set */
    return 0;
}

static double clamp(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

static double friction(const ModelData *d, double w_m) {
    return d->tau_coul * tanh(w_m / d->w_coul) + d->b_visc * w_m;
}

static double gear_output(const ModelData *d, double tau_m, double w_m) {
    if (tau_m * w_m >= 0.0) return d->gear_ratio * d->gear_efficiency * tau_m;
    return d->gear_ratio * tau_m / d->gear_efficiency;
}

void model_initialize(ModelData *d) {
    d->w_motor = d->gear_ratio * d->w_wheel;
    d->i = clamp(d->i, -d->I_max, d->I_max);
    d->tau_wheel = gear_output(d, d->k_t * d->i - friction(d, d->w_motor), d->w_motor);
    d->P_elec = clamp(d->U_cmd, -d->U_max, d->U_max) * d->i;
}

int model_do_step(ModelInstance *comp, double h) {
    ModelData *d = &comp->data;
    const double w_m = d->gear_ratio * d->w_wheel;
    const double U = clamp(d->U_cmd, -d->U_max, d->U_max);
    const double te = d->L / d->R;
    const double i0 = clamp(d->i, -d->I_max, d->I_max);
    const double i_ss = (U - d->k_t * w_m) / d->R;
    double s_free = h, lim = 0.0, a, q, energy, i1, tau_m;

    /* The free response would cross the limit at s_free; the amplifier can hold the limit only with a
     * terminal voltage R lim + k_t w_m within +-U_max (beyond it, e.g. a motor driven fast from outside,
     * the current exceeds I_max through the bridge's freewheel diodes: the free solution stands). */
    if (fabs(i_ss) > d->I_max &&
        fabs(d->R * (i_ss > 0.0 ? d->I_max : -d->I_max) + d->k_t * w_m) <= d->U_max) {
        lim = i_ss > 0.0 ? d->I_max : -d->I_max;
        s_free = -te * log((lim - i_ss) / (i0 - i_ss)); /* ratio in (0, 1]: i0 is within the limits */
        if (s_free > h) s_free = h;
    }
    a = exp(-s_free / te);
    q = i_ss * s_free + (i0 - i_ss) * te * (1.0 - a); /* charge over the free part */
    energy = U * q;
    i1 = i_ss + (i0 - i_ss) * a;
    if (s_free < h) { /* current held at the limit by a lower terminal voltage R lim + k_t w_m */
        const double rest = h - s_free;
        q += lim * rest;
        energy += (d->R * lim + d->k_t * w_m) * lim * rest;
        i1 = lim;
    }
    tau_m = d->k_t * q / h - friction(d, w_m);
    d->i = i1;
    d->tau_wheel = gear_output(d, tau_m, w_m);
    d->P_elec = energy / h;
    d->w_motor = w_m;
    if (!isfinite(d->i) || !isfinite(d->tau_wheel) || !isfinite(d->P_elec)) {
        fmu_log_error(comp, "fmi2DoStep: motor state became non-finite (i = %g, tau_wheel = %g)", d->i, d->tau_wheel);
        return 1;
    }
    return 0;
}

void model_calculate_values(ModelData *d) { d->w_motor = d->gear_ratio * d->w_wheel; }
