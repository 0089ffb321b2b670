/* BouncingBall mechanics (model.toml): M = m, F = F_in - m g, gap f = h, W = 1. */
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    M[0] = p[V_m];
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)t; (void)q; (void)v;
    F[0] = u[U_F] - p[V_m] * p[V_g];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    (void)p; (void)v;
    f[0] = q[0];
    W[0] = 1.0;
    Wdot_v[0] = 0.0;
}

void plant_outputs(double *r, const double *q, const double *v) {
    r[V_energy] = 0.5 * r[V_m] * v[0] * v[0] + r[V_m] * r[V_g] * q[0];
}
