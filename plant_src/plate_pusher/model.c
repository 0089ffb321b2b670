/* PlatePusher mechanics (model.toml): M = diag(m3, m3, m1, m2), F = (0, 0, u1, u2), f = A q + B. */
#include <math.h>
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    mass_diagonal(M, (double[]){p[V_m3], p[V_m3], p[V_m1], p[V_m2]});
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)p; (void)t; (void)q; (void)v;
    F[0] = 0.0;
    F[1] = 0.0;
    F[2] = u[U_u1];
    F[3] = u[U_u2];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    (void)v;
    double c1 = cos(p[V_theta1]), s1 = sin(p[V_theta1]), c2 = cos(p[V_theta2]), s2 = sin(p[V_theta2]);
    double A[8] = {c1, s1, -1.0, 0.0, c2, s2, 0.0, -1.0};
    double B[2] = {p[V_L1] * c1, -p[V_L2] * c2};
    for (int j = 0; j < 2; j++) {
        f[j] = B[j];
        for (int k = 0; k < 4; k++) {
            W[4 * j + k] = A[4 * j + k];
            f[j] += A[4 * j + k] * q[k];
        }
        Wdot_v[j] = 0.0;
    }
}
