/* TwoLinkArm mechanics (model.toml): joint angles q = (theta1, theta2); gaps y >= 0, x_w - x >= 0. */
#include <math.h>
#include "plant.h"

static void inertia(const double *p, double c2, double *M11, double *M12, double *M22) {
    double l1 = p[V_l1], l2 = p[V_l2], m1 = p[V_m1], m2 = p[V_m2];
    *M22 = p[V_I2] + m2 * l2 * l2 / 4.0;
    *M12 = *M22 + m2 * l1 * l2 * c2 / 2.0;
    *M11 = m1 * l1 * l1 / 4.0 + p[V_I1] + p[V_I2] + m2 * (l1 * l1 + l2 * l2 / 4.0 + l1 * l2 * c2);
}

void plant_mass(const double *p, const double *q, double *M) {
    inertia(p, cos(q[1]), &M[0], &M[1], &M[3]);
    M[2] = M[1];
}

/* F = tau - C(q, q') q' - G(q) */
void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)t;
    double l1 = p[V_l1], l2 = p[V_l2], m1 = p[V_m1], m2 = p[V_m2], g = p[V_g];
    double h = m2 * l1 * l2 * sin(q[1]), c12 = cos(q[0] + q[1]);
    F[0] = u[U_tau1] + h * (v[0] * v[1] + v[1] * v[1] / 2.0) - g * (l1 * cos(q[0]) * (m2 + m1 / 2.0) + m2 * l2 * c12 / 2.0);
    F[1] = u[U_tau2] - h * v[0] * v[0] / 2.0 - g * m2 * l2 * c12 / 2.0;
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    double l1 = p[V_l1], l2 = p[V_l2], a = q[0] + q[1], w12 = v[0] + v[1];
    double c1 = cos(q[0]), s1 = sin(q[0]), c12 = cos(a), s12 = sin(a);
    f[0] = l1 * s1 + l2 * s12;
    W[0] = l1 * c1 + l2 * c12;
    W[1] = l2 * c12;
    Wdot_v[0] = -l1 * s1 * v[0] * v[0] - l2 * s12 * w12 * w12;
    /* the wall x <= x_w; without it (wall = false) the spec's switch takes the contact away */
    f[1] = p[V_x_w] - l1 * c1 - l2 * c12;
    W[2] = l1 * s1 + l2 * s12;
    W[3] = l2 * s12;
    Wdot_v[1] = l1 * c1 * v[0] * v[0] + l2 * c12 * w12 * w12;
}

void plant_outputs(double *r, const double *q, const double *v) {
    double l1 = r[V_l1], l2 = r[V_l2], a = q[0] + q[1], w12 = v[0] + v[1];
    double M11, M12, M22, m1 = r[V_m1], m2 = r[V_m2], g = r[V_g];
    r[V_x] = l1 * cos(q[0]) + l2 * cos(a);
    r[V_y] = l1 * sin(q[0]) + l2 * sin(a);
    r[V_vx] = -l1 * sin(q[0]) * v[0] - l2 * sin(a) * w12;
    r[V_vy] = l1 * cos(q[0]) * v[0] + l2 * cos(a) * w12;
    inertia(r, cos(q[1]), &M11, &M12, &M22);
    double kinetic = 0.5 * (M11 * v[0] * v[0] + 2.0 * M12 * v[0] * v[1] + M22 * v[1] * v[1]);
    double potential = g * (m1 * l1 / 2.0 * sin(q[0]) + m2 * (l1 * sin(q[0]) + l2 / 2.0 * sin(a)));
    r[V_energy] = kinetic + potential;
}
