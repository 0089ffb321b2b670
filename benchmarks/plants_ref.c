/* plants_ref: the workloads of benchmarks/bench_plants.py solved by textbook methods in plain C,
 * the compiled baseline the plant FMUs are timed against (bench_plants.py compiles and runs it).
 *
 * usage: plants_ref ball G E H0 V0 STOP ZENO_GAP SECONDS
 *        plants_ref billiard X0 Y0 VX0 VY0 N SECONDS
 *        plants_ref arm RTOL STOP E TAU1 TAU2 THETA1 THETA2 OMEGA1 OMEGA2 L1 L2 M1 M2 I1 I2 G SECONDS
 *
 *   ball      flights in closed form, impacts at the exact roots of the quadratic h(t) = 0, Newton's
 *             law v+ = -e v-; once v+ is below sqrt(2 g ZENO_GAP) (the next bounce would rise less
 *             than ZENO_GAP) the rest of the geometric series is summed: rest at t + 2 v+ / (g (1 - e)).
 *   billiard  the unit disk, u = 0: straight flights to the root of |p + v t| = 1 (the positive
 *             one, without cancellation), reflection v+ = v- - 2 (v-.n) n with n = p / |p|, N impacts.
 *   arm       the two-link arm of plant_src/two_link_arm (ground contact y >= 0 only), constant joint
 *             torques: Dormand-Prince 5(4) with the usual step size control (atol = 1e-2 RTOL, no
 *             dense output); a step whose end has y < 0 is bisected on its length (each probe a
 *             new step from its start) to 1e-15 (1 + t), then Newton's law on the end effector,
 *             v+ = v- - (1 + e) (W v-) / (W M^-1 W^T) M^-1 W^T, and a restart, up to STOP.
 *
 * The solve is repeated until SECONDS of wall time have passed (at least once); its mean time is
 * reported. stdout: "seconds X" (per solve), "impacts N", then "t T" for every impact time, then
 * "final NAME VALUE" lines (%.17g). Exit status 0, 2 on bad usage. */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#define MAX_IMPACTS 100000

static double impacts[MAX_IMPACTS];
static int n_impacts;

static void impact_at(double t) {
    if (n_impacts < MAX_IMPACTS) impacts[n_impacts] = t;
    n_impacts++;
}

static double now(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---------------------------------------------------------------- ball */

static double ball_g, ball_e, ball_h0, ball_v0, ball_stop, ball_zeno;
static double ball_final[3];   /* h, v and the rest time (inf if it never rests) */

static void ball(void) {
    double g = ball_g, e = ball_e, v_rest = sqrt(2.0 * g * ball_zeno);
    /* first flight from (h0, v0): h0 + v0 t - g t^2 / 2 = 0, the positive root */
    double t = (ball_v0 + sqrt(ball_v0 * ball_v0 + 2.0 * g * ball_h0)) / g, v_minus = ball_v0 - g * t;
    double rest = INFINITY;
    n_impacts = 0;
    while (t <= ball_stop) {
        impact_at(t);
        double v_plus = -e * v_minus;
        if (v_plus < v_rest) {
            rest = t + 2.0 * v_plus / (g * (1.0 - e));
            break;
        }
        double flight = 2.0 * v_plus / g;   /* v+ t - g t^2 / 2 = 0 */
        if (t + flight > ball_stop) {       /* in flight at the stop time */
            double s = ball_stop - t;
            ball_final[0] = v_plus * s - 0.5 * g * s * s;
            ball_final[1] = v_plus - g * s;
            ball_final[2] = rest;
            return;
        }
        t += flight;
        v_minus = -v_plus;
    }
    ball_final[0] = ball_final[1] = 0.0;    /* at rest on the floor (the stop is past the rest time) */
    ball_final[2] = rest;
}

/* ---------------------------------------------------------------- billiard */

static double bil_p0[2], bil_v0[2];
static int bil_n;
static double bil_final[5];   /* x, y, vx, vy, energy */

static void billiard(void) {
    double p[2] = {bil_p0[0], bil_p0[1]}, v[2] = {bil_v0[0], bil_v0[1]}, t = 0.0;
    n_impacts = 0;
    for (int k = 0; k < bil_n; k++) {
        double a = v[0] * v[0] + v[1] * v[1], b = p[0] * v[0] + p[1] * v[1], c = p[0] * p[0] + p[1] * p[1] - 1.0;
        double d = sqrt(b * b - a * c);
        double dt = b <= 0.0 ? (-b + d) / a : -c / (b + d);
        t += dt;
        p[0] += v[0] * dt;
        p[1] += v[1] * dt;
        double r = hypot(p[0], p[1]);
        p[0] /= r;
        p[1] /= r;
        double vn = v[0] * p[0] + v[1] * p[1];
        v[0] -= 2.0 * vn * p[0];
        v[1] -= 2.0 * vn * p[1];
        impact_at(t);
    }
    bil_final[0] = p[0];
    bil_final[1] = p[1];
    bil_final[2] = v[0];
    bil_final[3] = v[1];
    bil_final[4] = 0.5 * (v[0] * v[0] + v[1] * v[1]);
}

/* ---------------------------------------------------------------- arm */

static double arm_rtol, arm_stop, arm_e, arm_tau[2], arm_y0[4];
static double L1, L2, M1, M2, J1, J2, G;
static double arm_final[5];   /* theta1, theta2, omega1, omega2, energy */
static long arm_rhs;

static void arm_mass(const double *q, double *m11, double *m12, double *m22) {
    double c2 = cos(q[1]);
    *m22 = J2 + M2 * L2 * L2 / 4.0;
    *m12 = *m22 + M2 * L1 * L2 * c2 / 2.0;
    *m11 = M1 * L1 * L1 / 4.0 + J1 + J2 + M2 * (L1 * L1 + L2 * L2 / 4.0 + L1 * L2 * c2);
}

/* y = (theta1, theta2, omega1, omega2): y' = (omega, M^-1 (tau - C(q, q') q' - G(q))) */
static void arm_f(const double *y, double *dy) {
    const double *q = y, *v = y + 2;
    double m11, m12, m22, h = M2 * L1 * L2 * sin(q[1]), c12 = cos(q[0] + q[1]);
    arm_mass(q, &m11, &m12, &m22);
    double f1 = arm_tau[0] + h * (v[0] * v[1] + v[1] * v[1] / 2.0) - G * (L1 * cos(q[0]) * (M2 + M1 / 2.0) + M2 * L2 * c12 / 2.0);
    double f2 = arm_tau[1] - h * v[0] * v[0] / 2.0 - G * M2 * L2 * c12 / 2.0;
    double det = m11 * m22 - m12 * m12;
    dy[0] = v[0];
    dy[1] = v[1];
    dy[2] = (m22 * f1 - m12 * f2) / det;
    dy[3] = (m11 * f2 - m12 * f1) / det;
    arm_rhs++;
}

static double arm_gap(const double *y) { return L1 * sin(y[0]) + L2 * sin(y[0] + y[1]); }

static double arm_energy(const double *y) {
    double m11, m12, m22, a = y[0] + y[1];
    arm_mass(y, &m11, &m12, &m22);
    double kinetic = 0.5 * (m11 * y[2] * y[2] + 2.0 * m12 * y[2] * y[3] + m22 * y[3] * y[3]);
    return kinetic + G * (M1 * L1 / 2.0 * sin(y[0]) + M2 * (L1 * sin(y[0]) + L2 / 2.0 * sin(a)));
}

/* one Dormand-Prince 5(4) step of length h from y (k1 = f(y)); the scaled error norm */
static double dopri(const double *y, const double *k1, double h, double *y1, double *k7) {
    static const double a21 = 1.0 / 5, a31 = 3.0 / 40, a32 = 9.0 / 40, a41 = 44.0 / 45, a42 = -56.0 / 15,
                        a43 = 32.0 / 9, a51 = 19372.0 / 6561, a52 = -25360.0 / 2187, a53 = 64448.0 / 6561,
                        a54 = -212.0 / 729, a61 = 9017.0 / 3168, a62 = -355.0 / 33, a63 = 46732.0 / 5247,
                        a64 = 49.0 / 176, a65 = -5103.0 / 18656, b1 = 35.0 / 384, b3 = 500.0 / 1113,
                        b4 = 125.0 / 192, b5 = -2187.0 / 6784, b6 = 11.0 / 84, e1 = 71.0 / 57600,
                        e3 = -71.0 / 16695, e4 = 71.0 / 1920, e5 = -17253.0 / 339200, e6 = 22.0 / 525,
                        e7 = -1.0 / 40;
    double k2[4], k3[4], k4[4], k5[4], k6[4], yt[4], err = 0.0;
    for (int i = 0; i < 4; i++) yt[i] = y[i] + h * a21 * k1[i];
    arm_f(yt, k2);
    for (int i = 0; i < 4; i++) yt[i] = y[i] + h * (a31 * k1[i] + a32 * k2[i]);
    arm_f(yt, k3);
    for (int i = 0; i < 4; i++) yt[i] = y[i] + h * (a41 * k1[i] + a42 * k2[i] + a43 * k3[i]);
    arm_f(yt, k4);
    for (int i = 0; i < 4; i++) yt[i] = y[i] + h * (a51 * k1[i] + a52 * k2[i] + a53 * k3[i] + a54 * k4[i]);
    arm_f(yt, k5);
    for (int i = 0; i < 4; i++) yt[i] = y[i] + h * (a61 * k1[i] + a62 * k2[i] + a63 * k3[i] + a64 * k4[i] + a65 * k5[i]);
    arm_f(yt, k6);
    for (int i = 0; i < 4; i++) y1[i] = y[i] + h * (b1 * k1[i] + b3 * k3[i] + b4 * k4[i] + b5 * k5[i] + b6 * k6[i]);
    arm_f(y1, k7);
    for (int i = 0; i < 4; i++) {
        double e = h * (e1 * k1[i] + e3 * k3[i] + e4 * k4[i] + e5 * k5[i] + e6 * k6[i] + e7 * k7[i]);
        double sc = 1e-2 * arm_rtol + arm_rtol * fmax(fabs(y[i]), fabs(y1[i]));
        err += (e / sc) * (e / sc);
    }
    return sqrt(err / 4.0);
}

static void arm(void) {
    double y[4], k1[4], y1[4], k7[4], t = 0.0, h = 1e-3;
    memcpy(y, arm_y0, sizeof y);
    n_impacts = 0;
    arm_rhs = 0;
    arm_f(y, k1);
    while (t < arm_stop) {
        if (t + h > arm_stop) h = arm_stop - t;
        double err = dopri(y, k1, h, y1, k7);
        double fac = err > 0.0 ? 0.9 * pow(err, -0.2) : 5.0;
        fac = fac < 0.2 ? 0.2 : fac > 5.0 ? 5.0 : fac;
        if (err > 1.0) {      /* rejected */
            h *= fac;
            continue;
        }
        if (arm_gap(y1) < 0.0) {   /* the end effector went through the ground: bisect the step's length */
            double lo = 0.0, hi = h;
            while (hi - lo > 1e-15 * (1.0 + t)) {
                double mid = 0.5 * (lo + hi);
                dopri(y, k1, mid, y1, k7);
                if (arm_gap(y1) < 0.0) hi = mid; else lo = mid;
            }
            dopri(y, k1, hi, y1, k7);
            t += hi;
            memcpy(y, y1, sizeof y);
            impact_at(t);
            /* Newton's law on the gap y: W = dy/dq */
            double m11, m12, m22, a = y[0] + y[1];
            arm_mass(y, &m11, &m12, &m22);
            double w1 = L1 * cos(y[0]) + L2 * cos(a), w2 = L2 * cos(a), det = m11 * m22 - m12 * m12;
            double mw1 = (m22 * w1 - m12 * w2) / det, mw2 = (m11 * w2 - m12 * w1) / det;   /* M^-1 W^T */
            double wv = w1 * y[2] + w2 * y[3], p = (1.0 + arm_e) * wv / (w1 * mw1 + w2 * mw2);
            y[2] -= p * mw1;
            y[3] -= p * mw2;
            arm_f(y, k1);
            continue;           /* the step size as it was */
        }
        t += h;
        memcpy(y, y1, sizeof y);
        memcpy(k1, k7, sizeof k1);
        h *= fac;
    }
    memcpy(arm_final, y, sizeof y);
    arm_final[4] = arm_energy(y);
}

/* ---------------------------------------------------------------- main */

static int usage(void) {
    fprintf(stderr, "usage: plants_ref ball G E H0 V0 STOP ZENO_GAP SECONDS\n"
                    "       plants_ref billiard X0 Y0 VX0 VY0 N SECONDS\n"
                    "       plants_ref arm RTOL STOP E TAU1 TAU2 THETA1 THETA2 OMEGA1 OMEGA2 L1 L2 M1 M2 I1 I2 G SECONDS\n");
    return 2;
}

static int numbers(int argc, char **argv, int n, double *x) {
    if (argc != n + 2) return 0;
    for (int i = 0; i < n; i++) {
        char *end;
        x[i] = strtod(argv[i + 2], &end);
        if (end == argv[i + 2] || *end) return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    double x[17], seconds;
    void (*solve)(void);
    const char *const *names;
    const double *final;
    int n_final;
    static const char *const ball_names[] = {"h", "v", "t_rest"};
    static const char *const bil_names[] = {"x", "y", "vx", "vy", "energy"};
    static const char *const arm_names[] = {"theta1", "theta2", "omega1", "omega2", "energy"};
    if (argc < 2) return usage();
    if (!strcmp(argv[1], "ball") && numbers(argc, argv, 7, x)) {
        ball_g = x[0], ball_e = x[1], ball_h0 = x[2], ball_v0 = x[3], ball_stop = x[4], ball_zeno = x[5];
        seconds = x[6], solve = ball, names = ball_names, final = ball_final, n_final = 3;
    } else if (!strcmp(argv[1], "billiard") && numbers(argc, argv, 6, x)) {
        bil_p0[0] = x[0], bil_p0[1] = x[1], bil_v0[0] = x[2], bil_v0[1] = x[3], bil_n = (int)x[4];
        seconds = x[5], solve = billiard, names = bil_names, final = bil_final, n_final = 5;
    } else if (!strcmp(argv[1], "arm") && numbers(argc, argv, 17, x)) {
        arm_rtol = x[0], arm_stop = x[1], arm_e = x[2], arm_tau[0] = x[3], arm_tau[1] = x[4];
        memcpy(arm_y0, x + 5, sizeof arm_y0);
        L1 = x[9], L2 = x[10], M1 = x[11], M2 = x[12], J1 = x[13], J2 = x[14], G = x[15];
        seconds = x[16], solve = arm, names = arm_names, final = arm_final, n_final = 5;
    } else {
        return usage();
    }
    long runs = 0;
    double t0 = now(), t1;
    do {
        solve();
        runs++;
        t1 = now();
    } while (t1 - t0 < seconds);
    printf("seconds %.9g\nruns %ld\nimpacts %d\n", (t1 - t0) / (double)runs, runs, n_impacts);
    if (solve == arm) printf("rhs %ld\n", arm_rhs);
    for (int k = 0; k < n_impacts && k < MAX_IMPACTS; k++) printf("t %.17g\n", impacts[k]);
    for (int i = 0; i < n_final; i++) printf("final %s %.17g\n", names[i], final[i]);
    return 0;
}
