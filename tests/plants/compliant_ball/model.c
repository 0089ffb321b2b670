/* CompliantBall (model.toml): m h'' = F - m g + max(0, -k h - c h') while h < 0. */
#include <math.h>
#include "model.h"

static void accel(const double *p, double F, const double y[2], double dy[2]) {
    double contact = y[0] < 0.0 ? fmax(0.0, -p[V_k] * y[0] - p[V_c] * y[1]) : 0.0;
    dy[0] = y[1];
    dy[1] = (F + contact) / p[V_m] - p[V_g];
}

int model_initialize(FmuState *s, Message *err) {
    (void)err;
    s->r[V_h] = s->r[V_h0];
    s->r[V_v] = 0.0;
    return 1;
}

int model_do_step(FmuState *s, ModelWork *w, double t_end, int event_return, Message *err) {
    (void)w;
    (void)event_return;   /* no events: a foreign-style FMU with its own integrator */
    (void)err;
    double y[2] = {s->r[V_h], s->r[V_v]}, t = s->time, u[NU];
    while (t < t_end) {
        double h = fmin(s->r[V_dt], t_end - t), k1[2], k2[2], k3[2], k4[2], yt[2];
        frame_inputs_at(s, t, u);
        accel(s->r, u[U_F], y, k1);
        for (int i = 0; i < 2; i++) yt[i] = y[i] + 0.5 * h * k1[i];
        frame_inputs_at(s, t + 0.5 * h, u);
        accel(s->r, u[U_F], yt, k2);
        for (int i = 0; i < 2; i++) yt[i] = y[i] + 0.5 * h * k2[i];
        accel(s->r, u[U_F], yt, k3);
        for (int i = 0; i < 2; i++) yt[i] = y[i] + h * k3[i];
        frame_inputs_at(s, t + h, u);
        accel(s->r, u[U_F], yt, k4);
        for (int i = 0; i < 2; i++) y[i] += h * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0;
        t += h;
    }
    s->r[V_h] = y[0];
    s->r[V_v] = y[1];
    s->time = t_end;
    return 1;
}

void model_outputs(FmuState *s) {
    (void)s;  /* the outputs are the state */
}

int model_output_derivative(FmuState *s, int idx, double *value) {
    (void)s; (void)idx; (void)value;
    return 0;
}
