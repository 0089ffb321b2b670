/* LinearProbe mechanics (model.toml): constant M, constant W, f = W q + c. */
#include "plant.h"

static const int M_IDX[4][4] = {
    {V_M11, V_M12, V_M13, V_M14},
    {V_M12, V_M22, V_M23, V_M24},
    {V_M13, V_M23, V_M33, V_M34},
    {V_M14, V_M24, V_M34, V_M44},
};
static const int W_IDX[4][4] = {
    {V_W11, V_W12, V_W13, V_W14},
    {V_W21, V_W22, V_W23, V_W24},
    {V_W31, V_W32, V_W33, V_W34},
    {V_W41, V_W42, V_W43, V_W44},
};
static const int C_IDX[4] = {V_c1, V_c2, V_c3, V_c4};

void plant_mass(const double *p, const double *q, double *M) {
    (void)q;
    for (int i = 0; i < 4; i++)
        for (int k = 0; k < 4; k++) M[i * 4 + k] = p[M_IDX[i][k]];
}

void plant_forces(const double *p, double t, const double *q, const double *v, const double *u, double *F) {
    (void)p; (void)t; (void)q; (void)v;
    F[0] = u[U_F1]; F[1] = u[U_F2]; F[2] = u[U_F3]; F[3] = u[U_F4];
}

void plant_gaps(const double *p, const double *q, const double *v, double *f, double *W, double *Wdot_v) {
    (void)v;
    for (int j = 0; j < 4; j++) {
        f[j] = p[C_IDX[j]];
        for (int k = 0; k < 4; k++) {
            W[j * 4 + k] = p[W_IDX[j][k]];
            f[j] += W[j * 4 + k] * q[k];
        }
        Wdot_v[j] = 0.0;
    }
}
