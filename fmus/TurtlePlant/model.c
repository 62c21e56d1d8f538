/* TurtlePlant: the Turtle's body on three omniwheels with tyre slip (design.md 4).
 *
 * Geometry (design.md 3, report eq. 2.1). Wheel i has drive direction d_i in the local frame,
 *   d_1 = (-1/2, -sqrt3/2), d_2 = (1, 0), d_3 = (-1/2, sqrt3/2),
 * and sits at p_i = R_i (d_iy, -d_ix) (wheel 2 at -90 deg, wheel 3 at 30 deg, wheel 1 at 150 deg), so
 * that the contact-point velocity along d_i is d_i . v_local + R_i phidot, eq. 2.1 exactly, for any R_i.
 * The roller direction e_i = (-d_iy, d_ix) is radial, so roller forces make no moment about the centre.
 *
 * State: x, y, phi, vx, vy, phidot (global frame) and per wheel its angle and angular speed w_i
 * (rim speed r_wheel w_i, positive along d_i). The wheel's rotational dynamics live here:
 *   J_wheel dw_i/dt = tau_i - r_wheel F_i,
 * with J_wheel = wheel inertia + gear_ratio^2 J_rotor: the motor FMU does not integrate its rotor, so the
 * rotor is counted exactly once. Default J_wheel = 5.0e-4 (omniwheel, ~0.4 kg at 5 cm: assumption)
 * + 12^2 * 1.42e-5 = 2.545e-3 kg m^2.
 * Body: m dV/dt = Rot(phi) sum_i (F_i d_i + G_i e_i) + F_ext,  J_z phiddot = sum_i R_i F_i + M_ext,
 * with F_ext applied at the centre of mass (so it shifts no load), M_ext about the vertical axis.
 *
 * Contact, per wheel, from the velocity of the contact point (the body's velocity there):
 *   drive direction: v_i = d_i . v_local + R_i phidot, slip s_i = (r w_i - v_i) / max(|r w_i|, |v_i|, v_eps)
 *     (the unified slip: bounded, defined at standstill; v_eps regularises it near zero speed),
 *     F_i = mu_scale_i N_i mu(min(|s_i|, 1)) sign(s_i), mu(l) = c1 (1 - exp(-c2 l)) - c3 l (Burckhardt),
 *     so F_i > 0 pushes the robot along +d_i when the rim runs faster than the ground (s_i > 0);
 *   roller direction: u_i = e_i . v_local (sliding of the free rollers),
 *     G_i = -mu_scale_i mu_roller N_i u_i / sqrt(u_i^2 + v_eps^2)   (regularised Coulomb);
 *   the two directions are independent (no friction ellipse).
 * Normal loads with load transfer: the body neither pitches nor rolls, so the moments about the centre of
 * mass (height h_cog above the centre) vanish. The horizontal contact force of wheel i is N_i times a
 * vector c_i that depends on the slips only, so the balance is linear in N and is solved exactly at
 * every evaluation (no lag, no iteration):
 *   sum N_i = m g,  sum (p_ix + h_cog c_ix) N_i = 0,  sum (p_iy + h_cog c_iy) N_i = 0.
 * A negative N_i (the robot would tip over) is clipped at 0 with a warning: outside the model.
 *
 * Integration: the tyre law is stiff near zero speed (mu slope c1 c2 ~ 21 over v_eps, against the small
 * J_wheel: eigenvalues up to ~1e5 1/s), so each doStep takes n_substeps equal internal steps per 1 ms
 * (default 20), each a step of the ROS2 W-method (Verwer et al. 1999: second order for any Jacobian
 * approximation, L-stable) with W = M + gamma h K on the six velocities, K = sum_i kF_i g_i g_i^T +
 * kG_i e_i e_i^T the positive part of the contact damping (the friction laws' slopes; the falling branch
 * beyond the peak is a physical instability and stays explicit: putting it into W made results worse).
 * Measured (tests/test_fmu_plant.py, an independent review against n_substeps = 320): in practice
 * first order (the Jacobian leaves out the slip denominator's and the loads' derivatives, and the slip
 * law has kinks), so the default is 20: in a 2 s full-torque x sprint where the robot spins out, the
 * end position is then within ~0.06 % of the converged one (0.145 % at 10), and halving the step moves
 * it by less than that.
 * Outputs: accelerations (ax, ay, phiddot), contact forces, loads and slips are evaluated at the end of
 * the step with the current inputs (F_ext, M_ext and mu_scale feed through directly; the torques act
 * through the wheel speeds only). acc.f is the ideal specific force at the mount point acc.r (local
 * frame), in the sensor frame: f_body = a_centre + alpha x r + omega x (omega x r) - g_vec with
 * g_vec = (0, 0, -g), acc.f = C^T f_body, C = Rz(yaw) Ry(pitch) Rx(roll) taking sensor-frame vectors to
 * the body frame, (roll, pitch, yaw) = acc.rpy. Default rpy = (0.3, -pi/2, 0): C's first column is then
 * (0, 0, 1), so the sensor's x axis is the body's z axis (report ch. 3) and a robot at rest reads
 * acc.f = (g, 0, 0); the 0.3 rad turns the sensor's y, z axes about it.
 */
#include <math.h>
#include <stddef.h>

#include "fmu_framework.h"

#define SQRT3_2 0.86602540378443864676
#define NV 6 /* velocity unknowns of the implicit step: ux, uy, phidot, w_1..3 */

#define P(field, min, excl) VAR_REAL, VAR_PARAMETER, offsetof(ModelData, field), min, excl
#define IN(field, min) VAR_REAL, VAR_INPUT, offsetof(ModelData, field), min, 0
#define OUT(field) VAR_REAL, VAR_OUTPUT, offsetof(ModelData, field), -INFINITY, 0

const VarInfo MODEL_VARIABLES[] = {
    [VR_m] = {"m", P(m, 0.0, 1)},
    [VR_J_z] = {"J_z", P(J_z, 0.0, 1)},
    [VR_r_wheel] = {"r_wheel", P(r_wheel, 0.0, 1)},
    [VR_R1] = {"R[1]", P(R[0], 0.0, 1)},
    [VR_R2] = {"R[2]", P(R[1], 0.0, 1)},
    [VR_R3] = {"R[3]", P(R[2], 0.0, 1)},
    [VR_J_wheel] = {"J_wheel", P(J_wheel, 0.0, 1)},
    [VR_h_cog] = {"h_cog", P(h_cog, 0.0, 0)},
    [VR_mu_c1] = {"mu.c1", P(c1, 0.0, 1)},
    [VR_mu_c2] = {"mu.c2", P(c2, 0.0, 1)},
    [VR_mu_c3] = {"mu.c3", P(c3, 0.0, 0)},
    [VR_mu_roller] = {"mu_roller", P(mu_roller, 0.0, 0)},
    [VR_v_eps] = {"v_eps", P(v_eps, 0.0, 1)},
    [VR_g] = {"g", P(g, 0.0, 1)},
    [VR_acc_r1] = {"acc.r[1]", P(acc_r[0], -INFINITY, 0)},
    [VR_acc_r2] = {"acc.r[2]", P(acc_r[1], -INFINITY, 0)},
    [VR_acc_r3] = {"acc.r[3]", P(acc_r[2], -INFINITY, 0)},
    [VR_acc_rpy1] = {"acc.rpy[1]", P(acc_rpy[0], -INFINITY, 0)},
    [VR_acc_rpy2] = {"acc.rpy[2]", P(acc_rpy[1], -INFINITY, 0)},
    [VR_acc_rpy3] = {"acc.rpy[3]", P(acc_rpy[2], -INFINITY, 0)},
    [VR_x0] = {"x0", P(x0, -INFINITY, 0)},
    [VR_y0] = {"y0", P(y0, -INFINITY, 0)},
    [VR_phi0] = {"phi0", P(phi0, -INFINITY, 0)},
    [VR_n_substeps] = {"n_substeps", VAR_INTEGER, VAR_PARAMETER, offsetof(ModelData, n_substeps), 1.0, 0, 1, 10000.0},
    [VR_tau1] = {"wheel[1].tau", IN(tau[0], -INFINITY)},
    [VR_tau2] = {"wheel[2].tau", IN(tau[1], -INFINITY)},
    [VR_tau3] = {"wheel[3].tau", IN(tau[2], -INFINITY)},
    [VR_mu_scale1] = {"wheel[1].mu_scale", IN(mu_scale[0], 0.0)},
    [VR_mu_scale2] = {"wheel[2].mu_scale", IN(mu_scale[1], 0.0)},
    [VR_mu_scale3] = {"wheel[3].mu_scale", IN(mu_scale[2], 0.0)},
    [VR_F_ext1] = {"F_ext[1]", IN(F_ext[0], -INFINITY)},
    [VR_F_ext2] = {"F_ext[2]", IN(F_ext[1], -INFINITY)},
    [VR_M_ext] = {"M_ext", IN(M_ext, -INFINITY)},
    [VR_x] = {"x", OUT(x)},
    [VR_y] = {"y", OUT(y)},
    [VR_phi] = {"phi", OUT(phi)},
    [VR_vx] = {"vx", OUT(vx)},
    [VR_vy] = {"vy", OUT(vy)},
    [VR_phidot] = {"phidot", OUT(phidot)},
    [VR_ax] = {"ax", OUT(ax)},
    [VR_ay] = {"ay", OUT(ay)},
    [VR_phiddot] = {"phiddot", OUT(phiddot)},
    [VR_angle1] = {"wheel[1].angle", OUT(angle[0])},
    [VR_angle2] = {"wheel[2].angle", OUT(angle[1])},
    [VR_angle3] = {"wheel[3].angle", OUT(angle[2])},
    [VR_w1] = {"wheel[1].w", OUT(w[0])},
    [VR_w2] = {"wheel[2].w", OUT(w[1])},
    [VR_w3] = {"wheel[3].w", OUT(w[2])},
    [VR_slip1] = {"wheel[1].slip", OUT(slip[0])},
    [VR_slip2] = {"wheel[2].slip", OUT(slip[1])},
    [VR_slip3] = {"wheel[3].slip", OUT(slip[2])},
    [VR_F1] = {"wheel[1].F", OUT(F[0])},
    [VR_F2] = {"wheel[2].F", OUT(F[1])},
    [VR_F3] = {"wheel[3].F", OUT(F[2])},
    [VR_N1] = {"wheel[1].N", OUT(N[0])},
    [VR_N2] = {"wheel[2].N", OUT(N[1])},
    [VR_N3] = {"wheel[3].N", OUT(N[2])},
    [VR_acc_f1] = {"acc.f[1]", OUT(acc_f[0])},
    [VR_acc_f2] = {"acc.f[2]", OUT(acc_f[1])},
    [VR_acc_f3] = {"acc.f[3]", OUT(acc_f[2])},
};
const size_t MODEL_N_VARIABLES = N_VARIABLES;

static const double DX[3] = {-0.5, 1.0, -0.5};
static const double DY[3] = {-SQRT3_2, 0.0, SQRT3_2};

void model_set_defaults(ModelData *d) {
    int i;
    d->m = 30.0;
    d->J_z = 0.5;
    d->r_wheel = 0.05;
    for (i = 0; i < 3; i++) d->R[i] = 0.20;
    d->J_wheel = 2.545e-3;
    d->h_cog = 0.12;
    d->c1 = 0.875;
    d->c2 = 23.99;
    d->c3 = 0.355;
    d->mu_roller = 0.02;
    d->v_eps = 0.02;
    d->g = 9.81;
    d->acc_r[0] = 0.12;
    d->acc_r[1] = -0.05;
    d->acc_r[2] = 0.10;
    d->acc_rpy[0] = 0.3;
    d->acc_rpy[1] = -1.5707963267948966;
    d->acc_rpy[2] = 0.0;
    d->x0 = d->y0 = d->phi0 = 0.0;
    d->n_substeps = 20;
    for (i = 0; i < 3; i++) {
        d->tau[i] = 0.0;
        d->mu_scale[i] = 1.0;
        d->angle[i] = d->w[i] = 0.0;
        d->slip[i] = d->F[i] = d->N[i] = d->acc_f[i] = 0.0;
    }
    d->F_ext[0] = d->F_ext[1] = d->M_ext = 0.0;
    d->x = d->y = d->phi = d->vx = d->vy = d->phidot = 0.0;
    d->ax = d->ay = d->phiddot = 0.0;
    d->lift_warned = 0;
}

int model_check_parameters(ModelInstance *comp) {
    (void)comp; /* every parameter has a one-sided range, checked when it is set */
    return 0;
}

void model_initialize(ModelData *d) {
    int i;
    d->x = d->x0;
    d->y = d->y0;
    d->phi = d->phi0;
    d->vx = d->vy = d->phidot = 0.0;
    for (i = 0; i < 3; i++) d->angle[i] = d->w[i] = 0.0;
}

/* ---------------------------------------------------------------------------------------------- */
/* Contact forces */

typedef struct {
    double slip[3], F[3], G[3], N[3]; /* slip, drive and roller force, normal load */
    double kF[3], kG[3];              /* dF/d(slip speed) >= 0 and -dG/d(roller speed) >= 0 */
    double fx, fy, mz;                /* resultant of the contact forces (local frame), moment about centre */
    int lifted;
} Contact;

/* Contact forces for local body velocity (ux, uy), yaw rate wz and wheel speeds w. */
static void contact(const ModelData *d, double ux, double uy, double wz, const double w[3], Contact *c) {
    double cx[3], cy[3], kd[3], kr[3], a[3], b[3], n[3], det, mg = d->m * d->g;
    int i;
    for (i = 0; i < 3; i++) {
        const double ex = -DY[i], ey = DX[i];
        const double v_d = DX[i] * ux + DY[i] * uy + d->R[i] * wz;
        const double v_r = ex * ux + ey * uy;
        const double rim = d->r_wheel * w[i];
        const double D = fmax(fmax(fabs(rim), fabs(v_d)), d->v_eps);
        const double s = (rim - v_d) / D;
        const double lam = fmin(fabs(s), 1.0);
        const double e = exp(-d->c2 * lam);
        const double ms = d->mu_scale[i];
        const double sr = sqrt(v_r * v_r + d->v_eps * d->v_eps);
        double mu = d->c1 * (1.0 - e) - d->c3 * lam;
        double dmu = fabs(s) < 1.0 ? d->c1 * d->c2 * e - d->c3 : 0.0;
        double phi_d, phi_r;
        if (mu < 0.0) mu = 0.0;
        if (dmu < 0.0) dmu = 0.0;
        phi_d = ms * mu * (s > 0.0 ? 1.0 : (s < 0.0 ? -1.0 : 0.0));
        phi_r = -ms * d->mu_roller * v_r / sr;
        kd[i] = ms * dmu / D;
        kr[i] = ms * d->mu_roller * d->v_eps * d->v_eps / (sr * sr * sr);
        cx[i] = phi_d * DX[i] + phi_r * ex; /* horizontal contact force per newton of normal load */
        cy[i] = phi_d * DY[i] + phi_r * ey;
        c->slip[i] = s;
        c->F[i] = phi_d; /* scaled by N below */
        c->G[i] = phi_r;
        /* rows of the load balance: moments about the centre of mass must vanish */
        a[i] = d->R[i] * DY[i] + d->h_cog * cx[i];  /* p_ix + h c_ix */
        b[i] = -d->R[i] * DX[i] + d->h_cog * cy[i]; /* p_iy + h c_iy */
    }
    /* [1 1 1; a; b] N = [m g; 0; 0]  =>  N = m g (a x b) / sum(a x b) */
    n[0] = a[1] * b[2] - a[2] * b[1];
    n[1] = a[2] * b[0] - a[0] * b[2];
    n[2] = a[0] * b[1] - a[1] * b[0];
    det = n[0] + n[1] + n[2];
    c->lifted = 0;
    if (!(det > 1e-12 * (d->R[0] * d->R[1] + d->R[1] * d->R[2] + d->R[2] * d->R[0]))) {
        c->lifted = 1; /* degenerate support: tipping; share the weight equally to stay finite */
        n[0] = n[1] = n[2] = det = 1.0;
    }
    c->fx = c->fy = c->mz = 0.0;
    for (i = 0; i < 3; i++) {
        double N = mg * n[i] / det;
        if (N < 0.0) {
            N = 0.0;
            c->lifted = 1;
        }
        c->N[i] = N;
        c->F[i] *= N;
        c->G[i] *= N;
        c->kF[i] = kd[i] * N;
        c->kG[i] = kr[i] * N;
        c->fx += c->F[i] * DX[i] - c->G[i] * DY[i];
        c->fy += c->F[i] * DY[i] + c->G[i] * DX[i];
        c->mz += d->R[i] * c->F[i];
    }
}

/* Solves A x = b in place (Gaussian elimination, partial pivoting); A is SPD here. Returns 0 if ok. */
static int solve6(double A[NV][NV], double b[NV]) {
    int i, j, k;
    for (k = 0; k < NV; k++) {
        int p = k;
        for (i = k + 1; i < NV; i++)
            if (fabs(A[i][k]) > fabs(A[p][k])) p = i;
        if (!(fabs(A[p][k]) > 0.0)) return 1;
        if (p != k) {
            double t;
            for (j = 0; j < NV; j++) {
                t = A[k][j]; A[k][j] = A[p][j]; A[p][j] = t;
            }
            t = b[k]; b[k] = b[p]; b[p] = t;
        }
        for (i = k + 1; i < NV; i++) {
            const double f = A[i][k] / A[k][k];
            if (f == 0.0) continue;
            for (j = k; j < NV; j++) A[i][j] -= f * A[k][j];
            b[i] -= f * b[k];
        }
    }
    for (i = NV - 1; i >= 0; i--) {
        double s = b[i];
        for (j = i + 1; j < NV; j++) s -= A[i][j] * b[j];
        b[i] = s / A[i][i];
    }
    return 0;
}

/* Generalized forces in the local frame of heading phi at the given state: Q = (fx, fy, mz, tau_i - r F_i),
 * with the contact damping K (positive part) if K is not NULL. */
static void gen_forces(const ModelData *d, double phi, double vx, double vy, double phidot, const double w[3],
                       double Q[NV], double K[NV][NV], int *lifted) {
    const double cp = cos(phi), sp = sin(phi);
    const double ux = cp * vx + sp * vy, uy = -sp * vx + cp * vy;
    Contact c;
    int i, j, k;
    contact(d, ux, uy, phidot, w, &c);
    *lifted |= c.lifted;
    Q[0] = c.fx + cp * d->F_ext[0] + sp * d->F_ext[1];
    Q[1] = c.fy - sp * d->F_ext[0] + cp * d->F_ext[1];
    Q[2] = c.mz + d->M_ext;
    for (i = 0; i < 3; i++) Q[3 + i] = d->tau[i] - d->r_wheel * c.F[i];
    if (!K) return;
    for (j = 0; j < NV; j++)
        for (k = 0; k < NV; k++) K[j][k] = 0.0;
    for (i = 0; i < 3; i++) {
        /* slip speed r w_i - v_i = g . (ux, uy, phidot, w): g = (-d_ix, -d_iy, -R_i, r e_i) */
        double g[NV] = {-DX[i], -DY[i], -d->R[i], 0.0, 0.0, 0.0};
        const double ex = -DY[i], ey = DX[i];
        g[3 + i] = d->r_wheel;
        for (j = 0; j < NV; j++)
            for (k = 0; k < NV; k++) K[j][k] += c.kF[i] * g[j] * g[k];
        K[0][0] += c.kG[i] * ex * ex;
        K[0][1] += c.kG[i] * ex * ey;
        K[1][0] += c.kG[i] * ey * ex;
        K[1][1] += c.kG[i] * ey * ey;
    }
}

/* One step of length h of the ROS2 W-method (Verwer et al. 1999; second order and L-stable for any
 * approximate Jacobian): W k1 = f(y), W k2 = f(y + h k1) - 2 k1, y += h (3/2 k1 + 1/2 k2), with
 * W = I - gamma h J and J the contact damping acting on the six velocities (in the local frame of the
 * step start; positions and angles are not stiff and get W = I). Returns 0 if ok. */
static int substep(ModelData *d, double h, int *lifted) {
    const double gamma = 1.0 + 0.70710678118654752440;
    const double phi = d->phi, cp = cos(phi), sp = sin(phi);
    double M[NV] = {d->m, d->m, d->J_z, d->J_wheel, d->J_wheel, d->J_wheel};
    double K[NV][NV], A[NV][NV], Q[NV], k1[NV], k2[NV], w2[3], c2, s2, qx, qy;
    double v1x, v1y, v2x, v2y, a1x, a1y, a2x, a2y;
    int i, j;

    /* stage 1: (M + gamma h K) k1 = Q(y_n); k are accelerations in the local frame of phi_n */
    gen_forces(d, phi, d->vx, d->vy, d->phidot, d->w, Q, K, lifted);
    for (i = 0; i < NV; i++) {
        for (j = 0; j < NV; j++) A[i][j] = gamma * h * K[i][j];
        A[i][i] += M[i];
        k1[i] = Q[i];
    }
    {
        double A1[NV][NV];
        for (i = 0; i < NV; i++)
            for (j = 0; j < NV; j++) A1[i][j] = A[i][j];
        if (solve6(A1, k1) != 0) return 1;
    }
    a1x = cp * k1[0] - sp * k1[1]; /* global acceleration of stage 1 */
    a1y = sp * k1[0] + cp * k1[1];

    /* stage 2 at y_n + h k1 (positions advance with the velocities of y_n) */
    v1x = d->vx + h * a1x;
    v1y = d->vy + h * a1y;
    for (i = 0; i < 3; i++) w2[i] = d->w[i] + h * k1[3 + i];
    gen_forces(d, phi + h * d->phidot, v1x, v1y, d->phidot + h * k1[2], w2, Q, NULL, lifted);
    c2 = cos(phi + h * d->phidot);
    s2 = sin(phi + h * d->phidot);
    qx = c2 * Q[0] - s2 * Q[1]; /* to the global frame, then to the frame of phi_n */
    qy = s2 * Q[0] + c2 * Q[1];
    k2[0] = cp * qx + sp * qy - 2.0 * M[0] * k1[0];
    k2[1] = -sp * qx + cp * qy - 2.0 * M[1] * k1[1];
    for (i = 2; i < NV; i++) k2[i] = Q[i] - 2.0 * M[i] * k1[i];
    if (solve6(A, k2) != 0) return 1;
    a2x = cp * k2[0] - sp * k2[1];
    a2y = sp * k2[0] + cp * k2[1];

    /* y_{n+1} = y_n + h (3/2 k1 + 1/2 k2); for a position the stage slopes are the velocities
     * v_n and (v_n + h k1_v) - 2 v_n */
    v2x = v1x - 2.0 * d->vx;
    v2y = v1y - 2.0 * d->vy;
    d->x += h * (1.5 * d->vx + 0.5 * v2x);
    d->y += h * (1.5 * d->vy + 0.5 * v2y);
    d->phi += h * (1.5 * d->phidot + 0.5 * (h * k1[2] - d->phidot));
    for (i = 0; i < 3; i++) d->angle[i] += h * (1.5 * d->w[i] + 0.5 * (h * k1[3 + i] - d->w[i]));
    d->vx += h * (1.5 * a1x + 0.5 * a2x);
    d->vy += h * (1.5 * a1y + 0.5 * a2y);
    d->phidot += h * (1.5 * k1[2] + 0.5 * k2[2]);
    for (i = 0; i < 3; i++) d->w[i] += h * (1.5 * k1[3 + i] + 0.5 * k2[3 + i]);
    return 0;
}

int model_do_step(ModelInstance *comp, double h) {
    ModelData *d = &comp->data;
    const double h_int = 1e-3 / d->n_substeps; /* internal steps divide 1 ms */
    const double n_steps = ceil(h / h_int - 1e-9); /* a double first: a long step must not overflow */
    int n, k, lifted = 0;
    if (!(n_steps <= 1e9)) {
        fmu_log_error(comp, "fmi2DoStep: a step of %g s needs %.3g internal steps (n_substeps = %d per ms); "
                      "take shorter communication steps", h, n_steps, d->n_substeps);
        return 1;
    }
    n = n_steps < 1.0 ? 1 : (int)n_steps;
    for (k = 0; k < n; k++) {
        if (substep(d, h / n, &lifted) != 0) {
            fmu_log_error(comp, "fmi2DoStep: singular contact system at t = %.9g", comp->time);
            return 1;
        }
    }
    if (!(isfinite(d->x) && isfinite(d->y) && isfinite(d->phi) && isfinite(d->vx) && isfinite(d->vy) &&
          isfinite(d->phidot) && isfinite(d->w[0]) && isfinite(d->w[1]) && isfinite(d->w[2]))) {
        fmu_log_error(comp, "fmi2DoStep: the state became non-finite at t = %.9g", comp->time + h);
        return 1;
    }
    if (lifted && !d->lift_warned) {
        d->lift_warned = 1;
        fmu_log_warning(comp, "a wheel's normal load fell to 0 near t = %.6g s: the robot would tip over "
                        "(h_cog = %g m); loads are clipped, results are outside the model", comp->time, d->h_cog);
    }
    return 0;
}

void model_calculate_values(ModelData *d) {
    const double cp = cos(d->phi), sp = sin(d->phi);
    const double ux = cp * d->vx + sp * d->vy, uy = -sp * d->vx + cp * d->vy;
    const double fex = cp * d->F_ext[0] + sp * d->F_ext[1], fey = -sp * d->F_ext[0] + cp * d->F_ext[1];
    const double cr = cos(d->acc_rpy[0]), sr = sin(d->acc_rpy[0]);
    const double cpi = cos(d->acc_rpy[1]), spi = sin(d->acc_rpy[1]);
    const double cy = cos(d->acc_rpy[2]), sy = sin(d->acc_rpy[2]);
    double C[3][3], f[3], alx, aly;
    Contact c;
    int i;

    contact(d, ux, uy, d->phidot, d->w, &c);
    for (i = 0; i < 3; i++) {
        d->slip[i] = c.slip[i];
        d->F[i] = c.F[i];
        d->N[i] = c.N[i];
    }
    alx = (c.fx + fex) / d->m; /* inertial acceleration of the centre, local axes */
    aly = (c.fy + fey) / d->m;
    d->phiddot = (c.mz + d->M_ext) / d->J_z;
    d->ax = cp * alx - sp * aly;
    d->ay = sp * alx + cp * aly;

    /* specific force at the mount point, body frame: a + alpha x r + omega x (omega x r) - g_vec */
    f[0] = alx - d->phiddot * d->acc_r[1] - d->phidot * d->phidot * d->acc_r[0];
    f[1] = aly + d->phiddot * d->acc_r[0] - d->phidot * d->phidot * d->acc_r[1];
    f[2] = d->g;
    /* C = Rz(yaw) Ry(pitch) Rx(roll): sensor frame -> body frame; the sensor reads C^T f */
    C[0][0] = cy * cpi; C[0][1] = cy * spi * sr - sy * cr; C[0][2] = cy * spi * cr + sy * sr;
    C[1][0] = sy * cpi; C[1][1] = sy * spi * sr + cy * cr; C[1][2] = sy * spi * cr - cy * sr;
    C[2][0] = -spi;     C[2][1] = cpi * sr;                C[2][2] = cpi * cr;
    for (i = 0; i < 3; i++) d->acc_f[i] = C[0][i] * f[0] + C[1][i] * f[1] + C[2][i] * f[2];
}
