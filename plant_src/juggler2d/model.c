/* Juggler2D mechanics (model.toml): q = (x, y, theta, Y), M = diag(m1, m1, I2, m2). */
#include <math.h>
#include "plant.h"

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    mass_diagonal(M, (double[]){p[V_m1], p[V_m1], p[V_I2], PAR_BOOL(p, lock_Y) ? 1.0 : p[V_m2]});
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)t; (void)q; (void)v;
    int locked = PAR_BOOL(p, lock_Y);
    F[0] = 0.0;
    F[1] = -p[V_m1] * p[V_g];
    F[2] = u[U_u1];
    F[3] = locked ? 0.0 : u[U_u2];
}

/* h = (y - Y) cos(phi) - x sin(phi), phi = theta +- alpha; a locked Y takes no contact force */
void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    int locked = PAR_BOOL(p, lock_Y);
    double dy = q[1] - q[3], dvy = v[1] - v[3], w = v[2];
    for (int j = 0; j < 2; j++) {
        double phi = q[2] + (j == 0 ? p[V_alpha] : -p[V_alpha]), c = cos(phi), s = sin(phi);
        double *Wj = &W[4 * j];
        f[j] = dy * c - q[0] * s;
        Wj[0] = -s;
        Wj[1] = c;
        Wj[2] = -dy * s - q[0] * c;
        Wj[3] = locked ? 0.0 : -c;
        Wdot_v[j] = -2.0 * w * (dvy * s + v[0] * c) + w * w * (q[0] * s - dy * c);
    }
}

/* a wedge of two faces needs an angle between them; a flat bar has one face; a locked pivot
 * does not move */
int plant_check(const double *p, Message *err) {
    if (PAR_BOOL(p, lock_Y) && p[V_VY0] != 0.0) {
        message_set(err, "lock_Y = true holds the pivot height Y fixed: its start velocity VY0 = %g must be 0 (or set lock_Y = false)", p[V_VY0]);
        return 1;
    }
    if (PAR_BOOL(p, wedge) && !(p[V_alpha] > 0.0)) {
        message_set(err, "wedge = true needs alpha > 0 (alpha = %g): two faces at theta +- 0 would be one; set wedge = false for a flat bar", p[V_alpha]);
        return 1;
    }
    if (!PAR_BOOL(p, wedge) && p[V_alpha] != 0.0) {
        message_set(err, "alpha = %g needs wedge = true (a flat bar has alpha = 0)", p[V_alpha]);
        return 1;
    }
    return 0;
}
