/* BacklashPair mechanics (model.toml): M = diag(m1, m2), F = (0, F), f = A q + B. */
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    mass_diagonal(M, (double[]){p[V_m1], p[V_m2]});
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)p; (void)t; (void)q; (void)v;
    F[0] = 0.0;
    F[1] = u[U_F];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    (void)v;
    f[0] = q[0] - q[1];
    f[1] = p[V_L] - q[0] + q[1];
    W[0] = 1.0;  W[1] = -1.0;
    W[2] = -1.0; W[3] = 1.0;
    Wdot_v[0] = 0.0;
    Wdot_v[1] = 0.0;
}
