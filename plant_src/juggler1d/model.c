/* Juggler1D mechanics (model.toml): M = diag(m1, m2), F = (-m1 g, u - m2 g), f = y1 - y2. */
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    mass_diagonal(M, (double[]){p[V_m1], p[V_m2]});
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)t; (void)q; (void)v;
    F[0] = -p[V_m1] * p[V_g];
    F[1] = u[U_u] - p[V_m2] * p[V_g];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    (void)p; (void)v;
    f[0] = q[0] - q[1];
    W[0] = 1.0;
    W[1] = -1.0;
    Wdot_v[0] = 0.0;
}
