/* DCMotor: Maxon RE 40 150 W 24 V (148867) with a 12:1 gearhead and a voltage/current-limited amplifier. */
#ifndef CONFIG_H
#define CONFIG_H

#define MODEL_IDENTIFIER "DCMotor"
#define MODEL_GUID "{b6934dba-6e4c-4fdc-9e56-26acb7f19f3a}"

/* Value references: the order of modelDescription.xml. */
enum {
    VR_R, VR_L, VR_k_t, VR_J_rotor, VR_gear_ratio, VR_gear_efficiency, VR_U_max, VR_I_max,
    VR_b_visc, VR_tau_coul, VR_w_coul,
    VR_U_cmd, VR_w_wheel,
    VR_tau_wheel, VR_i, VR_w_motor, VR_P_elec,
    N_VARIABLES
};

typedef struct {
    /* parameters */
    double R, L, k_t, J_rotor, gear_ratio, gear_efficiency, U_max, I_max, b_visc, tau_coul, w_coul;
    /* inputs */
    double U_cmd, w_wheel;
    /* state: armature current (A), also the output `i` */
    double i;
    /* outputs: means over the last step (tau_wheel, P_elec) and the motor speed now */
    double tau_wheel, w_motor, P_elec;
} ModelData;

#endif
