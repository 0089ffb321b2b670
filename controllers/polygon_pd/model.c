/* PolygonPD (model.toml): L. Menini and A. Tornambe, "Asymptotic tracking of periodic trajectories
 * for a simple mechanical system subject to nonsmooth impacts", IEEE Transactions on Automatic
 * Control 46(7), 1122-1126, 2001, eq. (12) tracking the N-gon q_dN(t) of its Sec. 2. */
#include <math.h>
#include "model.h"

#define PI 3.14159265358979323846

/* q_dN(t) and q_dN'(t+): on [k, k+1) the straight flight from vertex k to vertex k+1 */
static void polygon(double N, double t, double *qd, double *vd) {
    double beta = 2.0 * PI / N, k = floor(t), speed = 2.0 * sin(beta / 2.0);
    double heading = PI / 2.0 + beta / 2.0 + k * beta;
    vd[0] = speed * cos(heading);
    vd[1] = speed * sin(heading);
    qd[0] = cos(k * beta) + vd[0] * (t - k);
    qd[1] = sin(k * beta) + vd[1] * (t - k);
}

int model_initialize(FmuState *s, Message *err) {
    (void)s; (void)err;   /* N is an Integer parameter: the frame has checked its range (N >= 3) */
    return 1;
}

int model_do_step(FmuState *s, ModelWork *w, double t_end, int event_return, Message *err) {
    (void)event_return;
    (void)w;
    (void)err;
    s->time = t_end;  /* a static law: nothing to integrate */
    return 1;
}

void model_outputs(FmuState *s) {
    double u[NU], qd[2], vd[2], a = s->r[V_alpha];
    frame_inputs_at(s, s->time, u);
    polygon((double)s->z[Z_N], s->time, qd, vd);
    double ex = u[U_x] - qd[0], ey = u[U_y] - qd[1];
    s->r[V_ux] = -2.0 * a * (u[U_vx] - vd[0]) - a * a * ex;
    s->r[V_uy] = -2.0 * a * (u[U_vy] - vd[1]) - a * a * ey;
    s->r[V_x_d] = qd[0];
    s->r[V_y_d] = qd[1];
    s->r[V_vx_d] = vd[0];
    s->r[V_vy_d] = vd[1];
    s->r[V_error] = hypot(ex, ey);
    s->r[V_next_event_time] = floor(s->time) + 1.0;
}

int model_output_derivative(FmuState *s, int idx, double *value) {
    (void)s; (void)idx; (void)value;
    return 0;  /* the law is fed back with a zero-order hold */
}
