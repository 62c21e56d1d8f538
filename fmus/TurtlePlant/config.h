/* TurtlePlant: planar rigid body on three omniwheels with tyre slip (design.md 4). */
#ifndef CONFIG_H
#define CONFIG_H

#define MODEL_IDENTIFIER "TurtlePlant"
#define MODEL_GUID "{38cc8296-de9a-4e80-b844-a3fa42989ec7}"

/* Value references: the order of modelDescription.xml. */
enum {
    /* parameters */
    VR_m, VR_J_z, VR_r_wheel, VR_R1, VR_R2, VR_R3, VR_J_wheel, VR_h_cog, VR_mu_c1, VR_mu_c2, VR_mu_c3,
    VR_mu_roller, VR_v_eps, VR_g, VR_acc_r1, VR_acc_r2, VR_acc_r3, VR_acc_rpy1, VR_acc_rpy2, VR_acc_rpy3,
    VR_x0, VR_y0, VR_phi0, VR_n_substeps,
    /* inputs */
    VR_tau1, VR_tau2, VR_tau3, VR_mu_scale1, VR_mu_scale2, VR_mu_scale3, VR_F_ext1, VR_F_ext2, VR_M_ext,
    /* outputs */
    VR_x, VR_y, VR_phi, VR_vx, VR_vy, VR_phidot, VR_ax, VR_ay, VR_phiddot,
    VR_angle1, VR_angle2, VR_angle3, VR_w1, VR_w2, VR_w3, VR_slip1, VR_slip2, VR_slip3,
    VR_F1, VR_F2, VR_F3, VR_N1, VR_N2, VR_N3, VR_acc_f1, VR_acc_f2, VR_acc_f3,
    N_VARIABLES
};

typedef struct {
    /* parameters */
    double m, J_z, r_wheel, R[3], J_wheel, h_cog, c1, c2, c3, mu_roller, v_eps, g, acc_r[3], acc_rpy[3];
    double x0, y0, phi0;
    int n_substeps;
    /* inputs */
    double tau[3], mu_scale[3], F_ext[2], M_ext;
    /* state (also outputs): pose and velocity in the global frame, wheel angles and speeds */
    double x, y, phi, vx, vy, phidot, angle[3], w[3];
    /* outputs computed from state and inputs */
    double ax, ay, phiddot, slip[3], F[3], N[3], acc_f[3];
    int lift_warned; /* a wheel's normal load was clipped at 0 (tipping); warned once */
} ModelData;

#endif
