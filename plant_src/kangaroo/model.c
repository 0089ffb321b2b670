/* Kangaroo mechanics (model.toml): q = (x, y, theta1, theta2), M = diag(m1, m1, I1, I2). */
#include <math.h>
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    mass_diagonal(M, (double[]){p[V_m1], p[V_m1], p[V_I1], p[V_I2]});
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)t; (void)q; (void)v;
    F[0] = 0.0;
    F[1] = -p[V_m1] * p[V_g];
    F[2] = u[U_u];
    F[3] = -u[U_u];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    double l1 = p[V_l1], c = cos(q[2]), s = sin(q[2]);
    f[0] = q[1] + l1 * s;
    W[0] = 0.0;
    W[1] = 1.0;
    W[2] = l1 * c;
    W[3] = 0.0;
    Wdot_v[0] = -l1 * s * v[2] * v[2];
}

void plant_outputs(double *r, const double *q, const double *v) {
    (void)v;
    r[V_theta3] = r[V_I1] * q[2] + r[V_I2] * q[3];
}
