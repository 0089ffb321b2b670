/* CircleBilliard mechanics (model.toml): M = m I, F = u, f = (R^2 - x^2 - y^2) / (2R). */
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    mass_diagonal(M, (double[]){p[V_m], p[V_m]});
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)p; (void)t; (void)q; (void)v;
    F[0] = u[U_ux];
    F[1] = u[U_uy];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    double R = p[V_R];
    f[0] = (R * R - q[0] * q[0] - q[1] * q[1]) / (2.0 * R);
    W[0] = -q[0] / R;
    W[1] = -q[1] / R;
    Wdot_v[0] = -(v[0] * v[0] + v[1] * v[1]) / R;
}

void plant_outputs(double *r, const double *q, const double *v) {
    r[V_energy] = 0.5 * r[V_m] * (v[0] * v[0] + v[1] * v[1]);
    r[V_angular_momentum] = r[V_m] * (q[0] * v[1] - q[1] * v[0]);
}
