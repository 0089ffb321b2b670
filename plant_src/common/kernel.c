/* The nonsmooth kernel: one implementation of free flight, impacts, persistent contact and
 * accumulations of impacts for every mechanical plant (plant.h supplies the mechanics).
 *
 * Smooth phases: M v' = F + W_C^T lambda with the closed contacts C held bilaterally
 * (lambda = -D_C^-1 (W_C M^-1 F + Wdot_C v), D_C = W_C M^-1 W_C^T), integrated by the
 * Dormand-Prince 5(4) pair with its dense output (Hairer, Norsett & Wanner, Solving ODEs I,
 * Sec. II.5 and II.6). Drift from C is projected away after every step.
 *
 * Events, located on the dense output by Brent's method:
 *   - a gap f_i of an open contact crossing zero             -> impact (Newton/Moreau LCP)
 *   - a multiplier lambda_i of a closed contact crossing zero -> detachment (contact LCP)
 *     (an impact that sets a closed contact leaving detaches it too)
 *   - the end of a summed accumulation of impacts             -> contact closed
 *
 * Impact (bourgeot-brogliato-2005 eqs. 2-4): over the active set A,
 *   0 <= P  _|_  W_A v+ + e W_A v- >= 0,   v+ = v- + M^-1 W_A^T P,
 * solved as an LCP in the Delassus matrix D_A.
 * Persistent contact (bourgeot-brogliato-2005 eqs. 20-26): over the candidates K,
 *   0 <= lambda  _|_  D_K lambda + W_K M^-1 F + Wdot_K v >= 0.
 * Accumulation: after an impact with post-impact normal velocity w+ > 0 under a normal
 * acceleration a < 0, the remaining impacts form the geometric series of flight times
 * 2 w+ e^k / |a|, whose sum 2 w+ / (|a| (1 - e)) is the time left to the accumulation point.
 * Once the next bounce would rise less than `zeno_gap`, the series is summed instead of
 * simulated: the contact is held from then on and reported closed at the accumulation time.
 * This is exact when a is constant over the tail (the bouncing ball) and O(tail^2) otherwise. */
#include <float.h>
#include <math.h>
#include <string.h>
#include "plant.h"
#include "linalg.h"

#define NY (2 * NQ)
#define VEL_TOL 1e-9       /* a normal velocity below this is zero (m/s or rad/s) */
#define SAMPLES 4          /* points per step at which the event functions are sampled */
#define MAX_LOOP 50        /* events at one instant before the kernel gives up */

typedef struct {
    int ok;
    double L[NQ * NQ];       /* Cholesky factor of M */
    double F[NQ];
    double f[NC], W[NC * NQ], Wdv[NC];
    double MinvF[NQ];
    double MinvWT[NC * NQ];  /* row j holds M^-1 W_j^T */
    double lambda[NC];
    double a[NQ];
} Eval;

#define PAR(name) (s->r[name])

static double rtol(const FmuState *s) { return PAR(R_RTOL); }
static double atol_(const FmuState *s) { return PAR(R_ATOL); }
static double gap_tol(const FmuState *s) { return PAR(R_GAP_TOL); }
static double restitution(const FmuState *s, int j) { return PAR(IDX_E[j]); }

/* Whether an open contact approaching at w < -VEL_TOL with a gap within gap_tol is struck at t:
 * only if its gap is zero to rounding (of q, or of t: a root located on another step's dense
 * output lands within ~2e-15 (1 + |t|) s). At a slow approach gap_tol / |w| is a long flight. */
static int due_now(const Eval *ev, int j, const double *q, double t, double w) {
    double moved = 0.0;  /* what one rounding of q moves the gap by */
    for (int k = 0; k < NQ; k++) moved += fabs(ev->W[j * NQ + k] * q[k]);
    return ev->f[j] <= 4.0 * DBL_EPSILON * moved - w * 1e-14 * (1.0 + fabs(t));
}

static double dot(int n, const double *a, const double *b) {
    double s = 0.0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

/* Delassus matrix D = W_S M^-1 W_S^T of the contacts in `set` (bourgeot-brogliato-2005 eq. 3). */
static void delassus(const Eval *ev, const int *set, int n, double *D) {
    for (int i = 0; i < n; i++)
        for (int k = 0; k < n; k++) D[i * n + k] = dot(NQ, &ev->W[set[i] * NQ], &ev->MinvWT[set[k] * NQ]);
}

/* Mechanics at (t, q, v) with the contacts in `held` bilateral; ev->ok = 0 if M or D_C is singular. */
static void evaluate(const FmuState *s, double t, const double *q, const double *v, const int *held, Eval *ev) {
    double u[ALLOC(NU)];
    frame_inputs_at(s, t, u);
    plant_mass(s->r, q, ev->L);
    ev->ok = chol_factor(NQ, ev->L) == 0;
    plant_forces(s->r, t, q, v, u, ev->F);
    plant_gaps(s->r, q, v, ev->f, ev->W, ev->Wdv);
    memset(ev->lambda, 0, sizeof ev->lambda);
    memset(ev->a, 0, sizeof ev->a);
    if (!ev->ok) return;
    memcpy(ev->MinvF, ev->F, sizeof ev->F);
    chol_solve(NQ, ev->L, ev->MinvF);
    for (int j = 0; j < NC; j++) {
        memcpy(&ev->MinvWT[j * NQ], &ev->W[j * NQ], NQ * sizeof(double));
        chol_solve(NQ, ev->L, &ev->MinvWT[j * NQ]);
    }
    int C[NC], nc = 0;
    for (int j = 0; j < NC; j++) if (held[j]) C[nc++] = j;
    memcpy(ev->a, ev->MinvF, sizeof ev->a);
    if (nc == 0) return;
    double D[NC * NC] = {0}, lam[NC] = {0};
    delassus(ev, C, nc, D);
    for (int i = 0; i < nc; i++) lam[i] = -(dot(NQ, &ev->W[C[i] * NQ], ev->MinvF) + ev->Wdv[C[i]]);
    if (chol_factor(nc, D) != 0) { ev->ok = 0; return; }
    chol_solve(nc, D, lam);
    for (int i = 0; i < nc; i++) {
        ev->lambda[C[i]] = lam[i];
        for (int k = 0; k < NQ; k++) ev->a[k] += ev->MinvWT[C[i] * NQ + k] * lam[i];
    }
}

/* ---------------------------------------------------------------- Dormand-Prince 5(4) */

static const double A21 = 1.0 / 5;
static const double A31 = 3.0 / 40, A32 = 9.0 / 40;
static const double A41 = 44.0 / 45, A42 = -56.0 / 15, A43 = 32.0 / 9;
static const double A51 = 19372.0 / 6561, A52 = -25360.0 / 2187, A53 = 64448.0 / 6561, A54 = -212.0 / 729;
static const double A61 = 9017.0 / 3168, A62 = -355.0 / 33, A63 = 46732.0 / 5247, A64 = 49.0 / 176,
                    A65 = -5103.0 / 18656;
static const double B1 = 35.0 / 384, B3 = 500.0 / 1113, B4 = 125.0 / 192, B5 = -2187.0 / 6784, B6 = 11.0 / 84;
static const double E1 = 71.0 / 57600, E3 = -71.0 / 16695, E4 = 71.0 / 1920, E5 = -17253.0 / 339200,
                    E6 = 22.0 / 525, E7 = -1.0 / 40;
static const double D1 = -12715105075.0 / 11282082432.0, D3 = 87487479700.0 / 32700410799.0,
                    D4 = -10690763975.0 / 1880347072.0, D5 = 701980252875.0 / 199316789632.0,
                    D6 = -1453857185.0 / 822651844.0, D7 = 69997945.0 / 29380423.0;

typedef struct {
    double t0, h;
    double y0[NY], y1[NY];
    double rc[5][NY];  /* dense output coefficients */
} Step;

static int rhs(const FmuState *s, double t, const double *y, double *dy) {
    Eval ev;
    evaluate(s, t, y, y + NQ, s->model.closed, &ev);
    memcpy(dy, y + NQ, NQ * sizeof(double));
    memcpy(dy + NQ, ev.a, NQ * sizeof(double));
    return ev.ok;
}

static void dense(const Step *st, double t, double *y) {
    double th = (t - st->t0) / st->h, th1 = 1.0 - th;
    if (th >= 1.0) { memcpy(y, st->y1, sizeof st->y1); return; }
    if (th <= 0.0) { memcpy(y, st->y0, sizeof st->y0); return; }
    for (int i = 0; i < NY; i++)
        y[i] = st->rc[0][i] + th * (st->rc[1][i] + th1 * (st->rc[2][i] + th * (st->rc[3][i] + th1 * st->rc[4][i])));
}

/* One trial step; returns the scaled error norm (<= 1 accepts), or -1 if the mechanics failed. */
static double dopri_step(const FmuState *s, double t, double h, const double *y, Step *st) {
    double k[7][NY], yt[NY];
    int ok = rhs(s, t, y, k[0]);
#define STAGE(idx, c, expr) \
    for (int i = 0; i < NY; i++) yt[i] = y[i] + h * (expr); \
    ok = ok && rhs(s, t + (c) * h, yt, k[idx]);
    STAGE(1, 1.0 / 5, A21 * k[0][i])
    STAGE(2, 3.0 / 10, A31 * k[0][i] + A32 * k[1][i])
    STAGE(3, 4.0 / 5, A41 * k[0][i] + A42 * k[1][i] + A43 * k[2][i])
    STAGE(4, 8.0 / 9, A51 * k[0][i] + A52 * k[1][i] + A53 * k[2][i] + A54 * k[3][i])
    STAGE(5, 1.0, A61 * k[0][i] + A62 * k[1][i] + A63 * k[2][i] + A64 * k[3][i] + A65 * k[4][i])
    STAGE(6, 1.0, B1 * k[0][i] + B3 * k[2][i] + B4 * k[3][i] + B5 * k[4][i] + B6 * k[5][i])
#undef STAGE
    if (!ok) return -1.0;
    st->t0 = t;
    st->h = h;
    double err = 0.0;
    for (int i = 0; i < NY; i++) {
        st->y0[i] = y[i];
        st->y1[i] = yt[i];
        double e = h * (E1 * k[0][i] + E3 * k[2][i] + E4 * k[3][i] + E5 * k[4][i] + E6 * k[5][i] + E7 * k[6][i]);
        double sc = atol_(s) + rtol(s) * fmax(fabs(y[i]), fabs(yt[i]));
        err += (e / sc) * (e / sc);
        st->rc[0][i] = y[i];
        st->rc[1][i] = yt[i] - y[i];
        st->rc[2][i] = h * k[0][i] - st->rc[1][i];
        st->rc[3][i] = st->rc[1][i] - h * k[6][i] - st->rc[2][i];
        st->rc[4][i] = h * (D1 * k[0][i] + D3 * k[2][i] + D4 * k[3][i] + D5 * k[4][i] + D6 * k[5][i] + D7 * k[6][i]);
    }
    return sqrt(err / NY);
}

/* ---------------------------------------------------------------- events and contacts */

/* Reports an event of `kind` on contact j at t (cosim/contract.py says how): counted, and kept in
 * the contact masks of the step's start, of its first event instant after the start, and of its
 * last event instant. */
static void record_event(FmuState *s, int kind, int j, double t) {
    MechState *m = &s->model;
    unsigned bit = 1u << j;
    if (m->step_events == 0 || t != m->t_event) memset(m->last_contacts, 0, sizeof m->last_contacts);
    m->t_event = t;
    m->last_contacts[kind - 1] |= bit;
    m->step_events++;
    /* events at the step's start happened at a communication point: the master need not find them */
    if (t == m->t_step_start) {
        m->start_contacts[kind - 1] |= bit;
    } else if (!m->step_has_inner || t == m->t_step_event) {
        m->step_has_inner = 1;
        m->t_step_event = t;
        m->first_contacts[kind - 1] |= bit;
    }
}

/* Moves (q, v) onto the closed contacts: f_C(q) = 0 by Gauss-Newton in the kinetic metric, then
 * W_C v = 0. Returns 0 if the closed contacts are dependent. */
static int project(FmuState *s, double t) {
    MechState *m = &s->model;
    int C[NC], nc = 0, none[NC];
    for (int j = 0; j < NC; j++) {
        none[j] = 0;
        if (m->closed[j]) C[nc++] = j;
    }
    if (nc == 0) return 1;
    Eval ev;
    for (int pass = 0; pass < 4; pass++) {
        /* passes 0..2 correct positions, pass 3 velocities */
        evaluate(s, t, m->q, m->v, none, &ev);
        if (!ev.ok) return 0;
        double D[NC * NC] = {0}, r[NC] = {0}, worst = 0.0;
        delassus(&ev, C, nc, D);
        for (int i = 0; i < nc; i++) {
            r[i] = pass < 3 ? ev.f[C[i]] : dot(NQ, &ev.W[C[i] * NQ], m->v);
            worst = fmax(worst, fabs(r[i]));
        }
        if (pass < 3 && worst == 0.0) { pass = 2; continue; }
        if (chol_factor(nc, D) != 0) return 0;
        chol_solve(nc, D, r);
        double *x = pass < 3 ? m->q : m->v;
        for (int i = 0; i < nc; i++)
            for (int k = 0; k < NQ; k++) x[k] -= ev.MinvWT[C[i] * NQ + k] * r[i];
    }
    return 1;
}

/* Mechanics at the current state with no contact held: what the impact and contact LCPs need. */
static int evaluate_unconstrained(const FmuState *s, double t, Eval *ev, Message *err) {
    int none[NC];
    memset(none, 0, sizeof none);
    evaluate(s, t, s->model.q, s->model.v, none, ev);
    if (!ev->ok) message_set(err, "the mass matrix is not positive definite at t = %.17g s", t);
    return ev->ok;
}

/* The contacts the contact LCP decides on: the held ones and those touching with zero normal
 * velocity. Returns their number. */
static int contact_candidates(const FmuState *s, const Eval *ev, int *K) {
    int nk = 0;
    for (int j = 0; j < NC; j++) {
        double w = dot(NQ, &ev->W[j * NQ], s->model.v);
        if (s->model.closed[j] || (ev->f[j] <= gap_tol(s) && fabs(w) <= VEL_TOL)) K[nk++] = j;
    }
    return nk;
}

/* The contact LCP over K, 0 <= lambda _|_ D_K lambda + W_K M^-1 F + Wdot_K v >= 0 (W, M^-1 F and
 * M^-1 W^T of ev do not depend on which contacts ev held); *scale is the size of lambda it is
 * judged against. */
static int contact_lcp(const Eval *ev, const int *K, int nk, double *lam, double *scale) {
    double D[NC * NC] = {0}, b[NC] = {0}, acc[NC];
    delassus(ev, K, nk, D);
    *scale = 0.0;
    for (int i = 0; i < nk; i++) {
        b[i] = dot(NQ, &ev->W[K[i] * NQ], ev->MinvF) + ev->Wdv[K[i]];
        *scale = fmax(*scale, fabs(b[i]) / D[i * nk + i]);
    }
    return lcp_lemke(nk, D, b, lam, acc) == 0;
}

/* The contact LCP decides which contacts are closed. Returns 0 on failure. */
static int decide_contacts(FmuState *s, double t, Message *err) {
    MechState *m = &s->model;
    Eval ev;
    if (!evaluate_unconstrained(s, t, &ev, err)) return 0;
    int K[NC], nk = contact_candidates(s, &ev, K);
    if (nk == 0) return 1;
    double lam[NC], scale;
    if (!contact_lcp(&ev, K, nk, lam, &scale)) {
        message_set(err, "the contact LCP has no solution at t = %.17g s (dependent contacts?)", t);
        return 0;
    }
    for (int i = 0; i < nk; i++) {
        int j = K[i], was = m->closed[j];
        m->closed[j] = lam[i] > 1e-12 * (1.0 + scale);
        if (was && !m->closed[j]) {
            m->t_close[j] = INFINITY;
            record_event(s, EV_DETACHED, j, t);
        } else if (!was && m->closed[j]) {
            record_event(s, EV_CLOSED, j, t);
        }
    }
    if (!project(s, t)) { message_set(err, "the closed contacts are dependent at t = %.17g s", t); return 0; }
    return 1;
}

/* Solves the impact LCP over `act` from velocity vm; eff_e is the restitution used per contact. */
static int impact_lcp(const Eval *ev, const int *act, int na, const double *eff_e, const double *vm,
                      double *P, double *vp) {
    double D[NC * NC] = {0}, b[NC] = {0}, w[NC];
    delassus(ev, act, na, D);
    for (int i = 0; i < na; i++) b[i] = (1.0 + eff_e[i]) * dot(NQ, &ev->W[act[i] * NQ], vm);
    if (lcp_lemke(na, D, b, P, w) != 0) return 0;
    memcpy(vp, vm, NQ * sizeof(double));
    for (int i = 0; i < na; i++)
        for (int k = 0; k < NQ; k++) vp[k] += ev->MinvWT[act[i] * NQ + k] * P[i];
    return 1;
}

/* Impacts due now: open contacts touching with approaching velocity. Returns 0 on failure. */
static int impact(FmuState *s, double t, Message *err) {
    MechState *m = &s->model;
    Eval ev;
    if (!evaluate_unconstrained(s, t, &ev, err)) return 0;
    int act[NC], na = 0, approaching = 0, struck[NC];
    double e[NC], w[NC];
    for (int j = 0; j < NC; j++) {
        w[j] = dot(NQ, &ev.W[j * NQ], m->v);
        if (m->closed[j] || ev.f[j] <= gap_tol(s)) {
            e[na] = restitution(s, j);
            act[na++] = j;
        }
        /* the impact is on the open contacts that approach; closed ones only carry its reaction */
        struck[j] = !m->closed[j] && ev.f[j] <= gap_tol(s) && w[j] < -VEL_TOL;
        approaching |= struck[j];
    }
    if (!approaching) return decide_contacts(s, t, err);
    double P[NC], vp[NQ];
    if (!impact_lcp(&ev, act, na, e, m->v, P, vp)) {
        message_set(err, "the impact LCP has no solution at t = %.17g s", t);
        return 0;
    }
    /* contacts whose remaining bounces are below resolution: sum the series, hold the contact */
    int zeno = 0;
    double tail[NC];
    Eval evp;
    evaluate(s, t, m->q, vp, m->closed, &evp);
    for (int i = 0; i < na; i++) {
        int j = act[i];
        tail[i] = -1.0;
        double wp = dot(NQ, &ev.W[j * NQ], vp);
        double acc = dot(NQ, &ev.W[j * NQ], evp.a) + evp.Wdv[j];
        if (m->closed[j] || P[i] <= 0.0 || wp <= VEL_TOL || e[i] >= 1.0 || !(acc < 0.0)) continue;
        if (wp * wp / (2.0 * -acc) < PAR(R_ZENO_GAP)) {
            tail[i] = 2.0 * wp / (-acc * (1.0 - e[i]));
            e[i] = 0.0;
            zeno = 1;
        }
    }
    memcpy(m->v_pre, m->v, sizeof m->v_pre);
    if (zeno && !impact_lcp(&ev, act, na, e, m->v, P, vp)) {
        message_set(err, "the impact LCP has no solution at t = %.17g s", t);
        return 0;
    }
    memcpy(m->v, vp, sizeof m->v);
    for (int j = 0; j < NC; j++) m->impulse[j] = 0.0;
    for (int i = 0; i < na; i++) {
        m->impulse[act[i]] = P[i];
        if (tail[i] >= 0.0) {
            m->closed[act[i]] = 1;
            m->t_close[act[i]] = t + tail[i];
        }
    }
    m->impacts++;
    for (int j = 0; j < NC; j++)
        if (struck[j]) record_event(s, EV_IMPACT, j, t);
    /* a closed contact that the impact set leaving detaches at once (the contact LCP, at the
     * level of accelerations, would hold it and the projection would take its velocity away),
     * unless its flight from the post-impact state, the other contacts as they are, would rise
     * less than zeno_gap: below resolution, as for an accumulation */
    for (int i = 0; i < na; i++) {
        int j = act[i];
        double wp = dot(NQ, &ev.W[j * NQ], m->v);
        if (!m->closed[j] || tail[i] >= 0.0 || wp <= VEL_TOL) continue;
        int held[NC];
        memcpy(held, m->closed, sizeof held);
        held[j] = 0;
        Eval flight;
        evaluate(s, t, m->q, m->v, held, &flight);
        double acc = dot(NQ, &ev.W[j * NQ], flight.a) + flight.Wdv[j];
        if (!flight.ok || acc >= 0.0 || wp * wp / (2.0 * -acc) >= PAR(R_ZENO_GAP)) {
            m->closed[j] = 0;
            m->t_close[j] = INFINITY;
            record_event(s, EV_DETACHED, j, t);
        }
    }
    return decide_contacts(s, t, err);
}

/* Settles the state at time t: due impacts, closed contacts that pull, touching contacts that
 * press, and accumulation points reached. `located` is the open contact whose gap the step found
 * crossing zero at t (-1 if none): it is struck whatever rounding left of its gap. */
static int settle(FmuState *s, double t, int located, Message *err) {
    MechState *m = &s->model;
    for (int j = 0; j < NC; j++) {
        if (m->t_close[j] <= t + 1e-15 * (1.0 + fabs(t))) {
            m->t_close[j] = INFINITY;
            record_event(s, EV_CLOSED, j, t);
        }
    }
    Eval ev;
    evaluate(s, t, m->q, m->v, m->closed, &ev);
    if (!ev.ok) { message_set(err, "the mass matrix or the Delassus matrix of the closed contacts is singular at t = %.17g s", t); return 0; }
    int need_impact = 0, need_lcp = 0;
    for (int j = 0; j < NC; j++) {
        double w = dot(NQ, &ev.W[j * NQ], m->v);
        if (m->closed[j]) {
            need_lcp |= ev.lambda[j] <= 0.0;  /* -0.0 too: Brent can land exactly on the root */
        } else if (ev.f[j] <= gap_tol(s)) {
            need_impact |= w < -VEL_TOL && (j == located || due_now(&ev, j, m->q, t, w));
            need_lcp |= fabs(w) <= VEL_TOL && dot(NQ, &ev.W[j * NQ], ev.a) + ev.Wdv[j] < 0.0;
        }
    }
    if (need_impact) return impact(s, t, err);
    if (need_lcp) return decide_contacts(s, t, err);
    return 1;
}

/* Event functions on the dense output. An open contact that starts the step touching (just
 * struck or detached) is watched through the divided difference (f(t) - f(t0)) / (t - t0), which
 * starts at its normal velocity, so that the zero it starts on is not taken for a crossing. One
 * approaching with a gap still positive is watched by its gap: its root lies inside the step. */
typedef struct {
    int kind;    /* 0 gap, 1 multiplier */
    int j;
    int divided;
    double v0, f0;
} Monitor;

static double monitor_value(const FmuState *s, const Step *st, const Monitor *mo, double t, double *raw) {
    double y[NY];
    dense(st, t, y);
    if (mo->kind == 0) {
        double f[NC], W[NC * NQ], Wdv[NC];
        plant_gaps(s->r, y, y + NQ, f, W, Wdv);
        *raw = f[mo->j];
        if (!mo->divided) return f[mo->j];
        return t > st->t0 ? (f[mo->j] - mo->f0) / (t - st->t0) : mo->v0;
    }
    Eval ev;
    evaluate(s, t, y, y + NQ, s->model.closed, &ev);
    *raw = ev.lambda[mo->j];
    return ev.lambda[mo->j];
}

/* Brent's zeroin on [a, b] with g(a) >= 0 > g(b); returns the root to about 1e-15 s. */
static double locate(const FmuState *s, const Step *st, const Monitor *mo, double a, double fa, double b, double fb) {
    double c = a, fc = fa, d = b - a, e = d, raw;
    for (int it = 0; it < 200; it++) {
        if ((fb > 0) == (fc > 0)) { c = a; fc = fa; d = e = b - a; }
        if (fabs(fc) < fabs(fb)) { a = b; b = c; c = a; fa = fb; fb = fc; fc = fa; }
        double tol = 2.0 * 2.2e-16 * fabs(b) + 1e-16, m = 0.5 * (c - b);
        if (fabs(m) <= tol || fb == 0.0) break;
        if (fabs(e) >= tol && fabs(fa) > fabs(fb)) {
            double p, q, r, s0 = fb / fa;
            if (a == c) { p = 2.0 * m * s0; q = 1.0 - s0; }
            else {
                q = fa / fc; r = fb / fc;
                p = s0 * (2.0 * m * q * (q - r) - (b - a) * (r - 1.0));
                q = (q - 1.0) * (r - 1.0) * (s0 - 1.0);
            }
            if (p > 0) q = -q; else p = -p;
            if (2.0 * p < fmin(3.0 * m * q - fabs(tol * q), fabs(e * q))) { e = d; d = p / q; }
            else { d = m; e = m; }
        } else { d = m; e = m; }
        a = b; fa = fb;
        b += fabs(d) > tol ? d : (m > 0 ? tol : -tol);
        fb = monitor_value(s, st, mo, b, &raw);
    }
    /* the best estimate for a gap (taking the far side would bias every impact outward and
     * lengthen every flight); a multiplier must have crossed for the contact LCP to open it */
    return (mo->kind == 0 || fb <= 0.0) ? b : c;
}

/* Normal velocity W_j(q) v of contact j on the dense output: where it changes sign from
 * approaching to leaving, the gap has a minimum that the samples may straddle. */
static double gap_rate(const FmuState *s, const Step *st, int j, double t) {
    double y[NY], f[NC], W[NC * NQ], Wdv[NC];
    dense(st, t, y);
    plant_gaps(s->r, y, y + NQ, f, W, Wdv);
    return dot(NQ, &W[j * NQ], y + NQ);
}

/* The zero of an event function in (ta, tk] where it goes from ga >= 0 to gk < 0. */
static double bracket_zero(const FmuState *s, const Step *st, const Monitor *mo, double ta, double ga, double tk, double gk) {
    double raw;
    if (ga == 0.0) {
        /* starts on its zero (a contact just released with zero velocity): find where it is
         * positive first, or the event is at ta */
        for (int i = 1; i <= 60; i++) {
            double tp = ta + (tk - ta) * ldexp(1.0, -i);
            double gp = monitor_value(s, st, mo, tp, &raw);
            if (gp > 0.0) return locate(s, st, mo, tp, gp, tk, gk);
            if (tp == ta) break;
        }
        return ta;
    }
    return ga > 0.0 ? locate(s, st, mo, ta, ga, tk, gk) : ta;
}

/* Earliest event inside an accepted step, or a time > t1 if none; *gap_j is the open contact
 * whose raw gap gave it, else -1. The event functions are sampled at SAMPLES points;
 * between two samples where a gap stays positive but its normal velocity turns from approaching
 * to leaving, its minimum is found and tested as well. */
static double find_event(const FmuState *s, const Step *st, int *gap_j) {
    const MechState *m = &s->model;
    double t_first = INFINITY, raw;
    *gap_j = -1;
    Eval ev0;
    evaluate(s, st->t0, st->y0, st->y0 + NQ, m->closed, &ev0);
    for (int j = 0; j < NC; j++) {
        Monitor mo = {m->closed[j] ? 1 : 0, j, 0, 0.0, ev0.f[j]};
        double threshold, wa = 0.0;
        if (mo.kind == 0) {
            mo.v0 = dot(NQ, &ev0.W[j * NQ], st->y0 + NQ);
            mo.divided = ev0.f[j] <= gap_tol(s) && !(ev0.f[j] > 0.0 && mo.v0 < -VEL_TOL);
            wa = mo.v0;
            threshold = -1e-3 * gap_tol(s);
        } else {
            threshold = -1e-10 * (1.0 + fabs(ev0.lambda[j]));
        }
        double ta = st->t0, ga = mo.kind == 0 ? (mo.divided ? mo.v0 : ev0.f[j]) : ev0.lambda[j];
        for (int k = 1; k <= SAMPLES; k++) {
            double tk = k == SAMPLES ? st->t0 + st->h : st->t0 + st->h * k / SAMPLES;
            if (tk >= t_first) break;
            double gk = monitor_value(s, st, &mo, tk, &raw);
            if (gk < 0.0 && raw < threshold) {
                double tz = bracket_zero(s, st, &mo, ta, ga, tk, gk);
                if (tz < t_first) { t_first = tz; *gap_j = mo.kind == 0 && !mo.divided ? j : -1; }
                break;
            }
            if (mo.kind == 0) {
                double wk = gap_rate(s, st, j, tk);
                if (wa < 0.0 && wk > 0.0 && ga >= 0.0) {
                    double lo = ta, hi = tk;
                    for (int it = 0; it < 60 && hi - lo > 1e-15 * (1.0 + fabs(hi)); it++) {
                        double mid = 0.5 * (lo + hi);
                        if (gap_rate(s, st, j, mid) < 0.0) lo = mid; else hi = mid;
                    }
                    double gmin = monitor_value(s, st, &mo, hi, &raw);
                    if (gmin < 0.0 && raw < threshold) {
                        double tz = bracket_zero(s, st, &mo, ta, ga, hi, gmin);
                        if (tz < t_first) { t_first = tz; *gap_j = mo.divided ? -1 : j; }
                        break;
                    }
                }
                wa = wk;
            }
            ta = tk;
            ga = gk;
        }
    }
    return t_first;
}

/* ---------------------------------------------------------------- the model interface */

/* Appends the inputs at t to a failure message: a diverged controller (huge inputs) fails in the
 * same places as tight tolerances or stiff mechanics, and only the inputs tell them apart. */
static void append_inputs(const FmuState *s, double t, Message *err) {
#if NU > 0
    double u[NU];
    frame_inputs_at(s, t, u);
    message_append(err, "; inputs there:");
    for (int i = 0; i < NU; i++)
        for (int k = 0; k < NVARS; k++)
            if (MODEL_VARS[k].type == T_REAL && MODEL_VARS[k].causality == C_INPUT && MODEL_VARS[k].index == IDX_INPUT[i])
                message_append(err, "%s %s = %.3g", i ? "," : "", MODEL_VARS[k].name, u[i]);
#else
    (void)s; (void)t; (void)err;
#endif
}

static int check_loop(FmuState *s, double t, Message *err) {
    MechState *m = &s->model;
    if (t == m->t_loop) {
        if (++m->n_loop > MAX_LOOP) {
            message_set(err, "%d events at t = %.17g s without progress in time (chattering between contact modes)", MAX_LOOP, t);
            append_inputs(s, t, err);
            return 0;
        }
    } else {
        m->t_loop = t;
        m->n_loop = 0;
    }
    return 1;
}

int model_do_step(FmuState *s, double t_end, Message *err) {
    MechState *m = &s->model;
    double t = s->time, y[NY];
    m->step_events = 0;
    m->step_has_inner = 0;
    m->t_step_start = t;
    memset(m->start_contacts, 0, sizeof m->start_contacts);
    memset(m->first_contacts, 0, sizeof m->first_contacts);
    memset(m->last_contacts, 0, sizeof m->last_contacts);
    if (!settle(s, t, -1, err)) return 0;
    while (t < t_end) {
        double t_stop = t_end;
        for (int j = 0; j < NC; j++)
            if (m->t_close[j] < t_stop) t_stop = m->t_close[j];
        if (!(m->h_try > 0.0) || !isfinite(m->h_try)) m->h_try = 1e-3;  /* a state set from outside */
        double h = m->h_try;
        int clipped = t + h >= t_stop;
        if (clipped) h = t_stop - t;
        memcpy(y, m->q, sizeof m->q);
        memcpy(y + NQ, m->v, sizeof m->v);
        Step st;
        double e = dopri_step(s, t, h, y, &st);
        if (e < 0.0) {
            message_set(err, "the mass matrix or the Delassus matrix of the closed contacts became singular near t = %.17g s", t);
            return 0;
        }
        if (!isfinite(e)) {
            message_set(err, "the state became infinite or NaN near t = %.17g s: check the magnitudes of the parameters and inputs", t);
            append_inputs(s, t, err);
            return 0;
        }
        double fac = e == 0.0 ? 5.0 : fmin(5.0, fmax(0.2, 0.9 * pow(e, -0.2)));
        if (e > 1.0) {
            m->h_try = h * fmin(1.0, fac);
            if (m->h_try < 1e-14 * (1.0 + fabs(t)) || t + m->h_try == t) {
                message_set(err, "the step size fell below %.3g s at t = %.17g s (rtol and atol too tight, stiff mechanics, or inputs too large)", m->h_try, t);
                append_inputs(s, t, err);
                return 0;
            }
            continue;
        }
        if (!clipped || h * fac < m->h_try) m->h_try = h * fac;
        int gap_j;
        double te = find_event(s, &st, &gap_j);
        if (te <= st.t0 + st.h) {
            dense(&st, te, y);
            t = te;
        } else {
            memcpy(y, st.y1, sizeof y);
            t = clipped ? t_stop : st.t0 + st.h;
        }
        memcpy(m->q, y, sizeof m->q);
        memcpy(m->v, y + NQ, sizeof m->v);
        s->time = t;
        if (!project(s, t)) { message_set(err, "the closed contacts became dependent at t = %.17g s", t); return 0; }
        if (te <= st.t0 + st.h || t == t_stop) {
            if (!check_loop(s, t, err) || !settle(s, t, te <= st.t0 + st.h ? gap_j : -1, err)) return 0;
        }
    }
    s->time = t_end;
    return 1;
}

int model_initialize(FmuState *s, Message *err) {
    MechState *m = &s->model;
    memset(m, 0, sizeof *m);
#if HAS_PLANT_CHECK
    if (plant_check(s->r, err)) return 0;
#endif
    for (int i = 0; i < NQ; i++) {
        m->q[i] = PAR(IDX_Q0[i]);
        m->v[i] = PAR(IDX_V0[i]);
    }
    for (int j = 0; j < NC; j++) m->t_close[j] = INFINITY;
    m->h_try = 1e-3;
    m->t_event = s->time;
    m->t_step_event = s->time;
    m->t_loop = -INFINITY;
    int none[NC];
    memset(none, 0, sizeof none);
    Eval ev;
    evaluate(s, s->time, m->q, m->v, none, &ev);
    if (!ev.ok) { message_set(err, "the mass matrix M(q0) is not symmetric positive definite; check the mass and inertia parameters"); return 0; }
    for (int j = 0; j < NC; j++) {
        double w = dot(NQ, &ev.W[j * NQ], m->v);
        if (ev.f[j] < -gap_tol(s)) {
            message_set(err, "the initial state is inside the obstacle of contact '%s': its gap is %.6g < 0; choose start values (%s) with a gap >= 0",
                         CONTACT_NAMES[j], ev.f[j], START_VALUE_NAMES);
            return 0;
        }
        if (ev.f[j] <= gap_tol(s) && w < -VEL_TOL) {
            message_set(err, "the initial velocity goes into the closed contact '%s' (normal velocity %.6g < 0); start with a velocity that leaves or slides on it",
                         CONTACT_NAMES[j], w);
            return 0;
        }
    }
    if (!decide_contacts(s, s->time, err)) return 0;
    /* what initialization decided is the initial state, not an event of a step */
    m->step_events = 0;
    memset(m->start_contacts, 0, sizeof m->start_contacts);
    memset(m->first_contacts, 0, sizeof m->first_contacts);
    memset(m->last_contacts, 0, sizeof m->last_contacts);
    return 1;
}

void model_outputs(FmuState *s) {
    MechState *m = &s->model;
    Eval ev;
    evaluate(s, s->time, m->q, m->v, m->closed, &ev);
    for (int i = 0; i < NQ; i++) {
        s->r[IDX_Q[i]] = m->q[i];
        s->r[IDX_V[i]] = m->v[i];
        s->r[IDX_VPRE[i]] = m->v_pre[i];
    }
    /* Inputs set at this point may pull a closed contact (lambda < 0 held bilaterally); it opens
     * at the start of the next step. What it pushes with now is the contact LCP's answer. */
    double lam_out[NC];
    int pulled = 0;
    for (int j = 0; j < NC; j++) {
        lam_out[j] = m->closed[j] ? ev.lambda[j] : 0.0;
        pulled |= m->closed[j] && ev.lambda[j] < 0.0;     /* only set when M and D_C factored */
    }
    int K[NC], nk = pulled ? contact_candidates(s, &ev, K) : 0;
    double lam[NC], scale;
    if (nk > 0 && contact_lcp(&ev, K, nk, lam, &scale))
        for (int i = 0; i < nk; i++) lam_out[K[i]] = lam[i];
    for (int j = 0; j < NC; j++) {
        s->r[IDX_GAP[j]] = ev.f[j];
        s->r[IDX_LAMBDA[j]] = lam_out[j];
        s->r[IDX_IMPULSE[j]] = m->impulse[j];
        s->b[IDX_CLOSED[j]] = m->closed[j] && m->t_close[j] == INFINITY;
    }
    s->r[R_T_EVENT] = m->t_event;
    s->r[R_T_STEP_EVENT] = m->step_has_inner ? m->t_step_event : s->time;
    s->z[Z_IMPACTS] = m->impacts;
    s->z[Z_STEP_EVENTS] = m->step_events;
    static const int start_masks[] = Z_STEP_START_MASKS, first_masks[] = Z_STEP_FIRST_MASKS, last_masks[] = Z_STEP_LAST_MASKS;
    for (int k = 0; k < N_EVENT_KINDS; k++) {
        s->z[start_masks[k]] = (int)m->start_contacts[k];
        s->z[first_masks[k]] = (int)m->first_contacts[k];
        s->z[last_masks[k]] = (int)m->last_contacts[k];
    }
#if HAS_PLANT_OUTPUTS
    plant_outputs(s->r, m->q, m->v);
#endif
}

int model_output_derivative(FmuState *s, int idx, double *value) {
    MechState *m = &s->model;
    Eval ev;
    evaluate(s, s->time, m->q, m->v, m->closed, &ev);
    if (!ev.ok) return 0;
    for (int i = 0; i < NQ; i++) {
        if (idx == IDX_Q[i]) { *value = m->v[i]; return 1; }
        if (idx == IDX_V[i]) { *value = ev.a[i]; return 1; }
    }
    for (int j = 0; j < NC; j++)
        if (idx == IDX_GAP[j]) { *value = dot(NQ, &ev.W[j * NQ], m->v); return 1; }
    /* any other output (contact forces, plant outputs): central difference along the flow,
     * state and inputs moved together by +-h */
    double h = 1e-6 * (1.0 + fabs(s->time));
    FmuState plus = *s, minus = *s;
    for (int i = 0; i < NQ; i++) {
        plus.model.q[i] += h * m->v[i];
        plus.model.v[i] += h * ev.a[i];
        minus.model.q[i] -= h * m->v[i];
        minus.model.v[i] -= h * ev.a[i];
    }
    plus.time += h;
    minus.time -= h;
    model_outputs(&plus);
    model_outputs(&minus);
    *value = (plus.r[idx] - minus.r[idx]) / (2.0 * h);
    return isfinite(*value);
}
