/* Small dense linear algebra of the nonsmooth kernel, and its LCP solver.
 *
 *   chol_factor / chol_solve: Cholesky factorization M = L L^T of a symmetric positive definite
 *       matrix (the mass matrix, the Delassus matrix of held contacts) and the solve with it.
 *   lcp_solve / lcp_lemke: the impact LCP (A = Delassus matrix W M^-1 W^T, b = (1 + e) W v-) and
 *       the contact LCP (b = W M^-1 F + Wdot v),  w = A z + b,  0 <= z _|_ w >= 0,  by Lemke's
 *       complementary pivoting method with the lexicographic minimum-ratio rule, and a check of
 *       the answer against the original A and b.
 *
 * Sources: R. W. Cottle, J.-S. Pang & R. E. Stone, The Linear Complementarity Problem (Academic
 * Press 1992), Sec. 4.4 (Lemke's method; its termination for P-matrices, and for copositive-plus
 * matrices such as positive semidefinite Delassus matrices with a solution whenever the LCP has
 * one), and the book's lexicographic resolution of degeneracy; K. G. Murty, Linear
 * Complementarity, Linear and Nonlinear Programming (Heldermann 1988), Ch. 2 (the complementary
 * pivot algorithm and its lexico minimum ratio rule, which cannot cycle). */
#include <math.h>
#include <stddef.h>
#include "linalg.h"

int chol_factor(int n, double *A) {
    for (int j = 0; j < n; j++) {
        double d = A[j * n + j];
        for (int k = 0; k < j; k++) d -= A[j * n + k] * A[j * n + k];
        /* relative pivot test: a singular or indefinite matrix must be refused, not factored */
        if (!(d > 1e-14 * fabs(A[j * n + j])) || !(d > 0.0)) return -1;
        double ljj = sqrt(d);
        A[j * n + j] = ljj;
        for (int i = j + 1; i < n; i++) {
            double s = A[i * n + j];
            for (int k = 0; k < j; k++) s -= A[i * n + k] * A[j * n + k];
            A[i * n + j] = s / ljj;
        }
        for (int i = 0; i < j; i++) A[i * n + j] = 0.0;
    }
    return 0;
}

void chol_solve(int n, const double *L, double *b) {
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++) s -= L[i * n + k] * b[k];
        b[i] = s / L[i * n + i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = b[i];
        for (int k = i + 1; k < n; k++) s -= L[k * n + i] * b[k];
        b[i] = s / L[i * n + i];
    }
}


/* ------------------------------------------------------------------ Lemke's method
 * The tableau holds B^-1 [I | -A | -e | b] for the current basis B of the system
 *     I w - A z - e z0 = b
 * (e = all ones, z0 the artificial variable): columns w (0..m-1), z (m..2m-1), z0 (2m) and the
 * right-hand side (2m+1), which holds the values of the basic variables. Its w-columns are B^-1:
 * the lexicographic rule below reads them. */
#define TCOLS (2 * KMAX + 2)

/* A column entry at or below this is not a pivot (the tableau is unit-free: A is scaled to a
 * unit diagonal first). Unchanged from the rule without lexicographic ties. */
#define PIV_TOL 1e-13

/* A tie in the ratio test: two ratios r = rhs / t equal within a relative rounding tolerance,
 * TIE_TOL = 1e-12 of their own size or of the size s / t that a rounding of the right-hand side at
 * the problem's scale gives them (s = max |b| of the scaled LCP, t the column entry):
 *     |r_i - r_k| <= TIE_TOL (|r_i| + |r_k| + s / t_i + s / t_k),
 * so that a basic value that is zero but for rounding (a degenerate one) ties with an exact zero.
 * The rounding of a few dozen pivots stays far below 1e-12; ratios closer than that cannot be
 * told apart in double precision anyway. Without a tie the rule picks the strict minimum: the
 * pivot of the rule it replaced (ties, within an absolute 1e-15, to z0, else to the first row). */
#define TIE_TOL 1e-12

static int tie(double ri, double rk, double ti, double tk, double s) {
    return fabs(ri - rk) <= TIE_TOL * (fabs(ri) + fabs(rk) + s / ti + s / tk);
}

static void pivot(int m, double T[][TCOLS], int row, int col) {
    int nc = 2 * m + 2;
    double p = T[row][col];
    for (int j = 0; j < nc; j++) T[row][j] /= p;
    for (int i = 0; i < m; i++) {
        if (i == row || T[i][col] == 0.0) continue;
        double f = T[i][col];
        for (int j = 0; j < nc; j++) T[i][j] -= f * T[row][j];
    }
}

/* Whether row i precedes row k lexicographically in the rows of B^-1 divided by the entering
 * column's entries t_i, t_k (both > 0). The rows of B^-1 are independent, so exactly two rows
 * never compare equal; entries equal to rounding (B^-1 is unit-free, of size ~1) are passed over. */
static int lex_less(int m, double T[][TCOLS], int i, int k, int col) {
    double ti = T[i][col], tk = T[k][col];
    for (int j = 0; j < m; j++) {
        double a = T[i][j] / ti, c = T[k][j] / tk;
        if (!tie(a, c, ti, tk, 1.0)) return a < c;
    }
    return 0;
}

/* Lemke's method on the scaled LCP; z gets the solution. Returns LCP_OK, LCP_RAY or
 * LCP_MAX_PIVOTS.
 *
 * Why the lexicographic rule: on a degenerate LCP (zeros in b, coincident contacts, a point in
 * a corner struck on both walls) the ratio test has ties, and a fixed tie-break (first row)
 * can revisit a basis and cycle for ever. Choosing among the tied rows the one whose row of
 * B^-1, divided by its column entry, is lexicographically smallest is Lemke's method on the
 * perturbed LCP b + (eps, eps^2, ..., eps^m) for an infinitesimal eps, which is nondegenerate:
 * each basis is visited at most once, so the method ends (Cottle-Pang-Stone Sec. 4.4, Murty
 * Ch. 2). The rows of [rhs | B^-1] must start lexicographically positive; the first pivot (z0
 * in, the row of the most negative b_i out) does that when its ties go to the last such row.
 * Ties that include z0's row still go to it: that pivot ends the method with a solution, where
 * passing it over can leave z0 basic at level 0 and end on a ray beside a solution. */
static int lemke(int m, const double *A, const double *b, double *z) {
    double T[KMAX][TCOLS];
    int basis[KMAX];
    int rhs = 2 * m + 1, art = 2 * m;
    for (int i = 0; i < m; i++) z[i] = 0.0;
    if (m == 0) return LCP_OK;
    int r = 0;
    double bmax = 0.0;  /* the scale of the basic values: what the right-hand side is rounded against */
    for (int i = 0; i < m; i++) {
        if (b[i] < b[r]) r = i;
        bmax = fmax(bmax, fabs(b[i]));
    }
    double bmin = b[r];
    if (bmin >= 0.0) return LCP_OK;  /* z = 0, w = b */
    for (int i = r + 1; i < m; i++)  /* the lexicographic tie-break: the last of the minima */
        if (tie(b[i], bmin, 1.0, 1.0, bmax)) r = i;
    for (int i = 0; i < m; i++) {
        for (int j = 0; j < 2 * m + 2; j++) T[i][j] = 0.0;
        T[i][i] = 1.0;
        for (int j = 0; j < m; j++) T[i][m + j] = -A[i * m + j];
        T[i][art] = -1.0;
        T[i][rhs] = b[i];
        basis[i] = i;
    }
    pivot(m, T, r, art);
    int leaving = r; /* w_r leaves the basis for z0 */
    basis[r] = art;
    for (int iter = 0; iter < 50 * (m + 1); iter++) {
        int entering = leaving < m ? leaving + m : leaving - m;
        /* minimum-ratio test: the strict minimum first, then the rows tied with it */
        int imin = -1;
        double rmin = INFINITY;
        for (int i = 0; i < m; i++) {
            if (T[i][entering] <= PIV_TOL) continue;
            double ratio = T[i][rhs] / T[i][entering];
            if (ratio < rmin) {
                rmin = ratio;
                imin = i;
            }
        }
        if (imin < 0) return LCP_RAY;
        int row = imin;
        for (int i = 0; i < m; i++) {
            if (i == imin || T[i][entering] <= PIV_TOL) continue;
            if (!tie(T[i][rhs] / T[i][entering], rmin, T[i][entering], T[imin][entering], bmax)) continue;
            if (basis[i] == art) { row = i; break; }
            if (basis[row] != art && lex_less(m, T, i, row, entering)) row = i;
        }
        pivot(m, T, row, entering);
        leaving = basis[row];
        basis[row] = entering;
        if (leaving == art) {
            for (int i = 0; i < m; i++)
                if (basis[i] >= m && basis[i] < 2 * m) z[basis[i] - m] = T[i][rhs];
            return LCP_OK;
        }
    }
    return LCP_MAX_PIVOTS;
}

/* Scales A to a unit diagonal first (A_s = D A D, b_s = D b, z = D z_s with D_ii = 1/sqrt(A_ii)),
 * so that the pivot and tie tolerances are relative: a Delassus matrix is in 1/kg (or 1/(kg m^2)
 * for a rotational contact), and a heavy or a light plant must be solved alike. The answer is
 * then checked against the original A and b, not the tableau: pivoting on a small entry of an
 * ill-conditioned Delassus matrix can lose every digit without any sign in the tableau. */
int lcp_solve(int m, const double *A, const double *b, double *z, double *w, double *residual) {
    if (residual) *residual = INFINITY;
    if (m < 0 || m > KMAX) return LCP_BAD_INPUT;
    int finite = 1;
    for (int i = 0; i < m * m; i++) finite &= isfinite(A[i]) != 0;
    for (int i = 0; i < m; i++) finite &= isfinite(b[i]) != 0;
    if (!finite) {
        for (int i = 0; i < m; i++) { z[i] = 0.0; w[i] = b[i]; }
        return LCP_BAD_INPUT;
    }
    double sc[KMAX], As[KMAX * KMAX], bs[KMAX], zs[KMAX];
    for (int i = 0; i < m; i++) sc[i] = A[i * m + i] > 0.0 ? 1.0 / sqrt(A[i * m + i]) : 1.0;
    for (int i = 0; i < m; i++) {
        bs[i] = sc[i] * b[i];
        for (int j = 0; j < m; j++) As[i * m + j] = sc[i] * A[i * m + j] * sc[j];
    }
    int status = lemke(m, As, bs, zs);
    if (status != LCP_OK) {
        for (int i = 0; i < m; i++) { z[i] = 0.0; w[i] = b[i]; }
        return status;
    }
    for (int i = 0; i < m; i++) z[i] = zs[i] * sc[i];
    for (int i = 0; i < m; i++) {
        double s = b[i];
        for (int j = 0; j < m; j++) s += A[i * m + j] * z[j];
        w[i] = s;
    }
    /* The check (linalg.h), in the scaled variables zs = z / d, ws = d w: there every z_i and
     * every w_i is in one unit, so one scale serves all the z (sz) and one all the w (sw). */
    double sb = 0.0, sz = 0.0, amax = 0.0, res = 0.0;
    for (int i = 0; i < m; i++) {
        sb = fmax(sb, fabs(bs[i]));
        sz = fmax(sz, fabs(z[i] / sc[i]));
        for (int j = 0; j < m; j++) amax = fmax(amax, fabs(As[i * m + j]));
    }
    double sw = fmax(sb, sqrt(sb * amax * sz));
    for (int i = 0; i < m; i++) {
        if (sz > 0.0) res = fmax(res, -(z[i] / sc[i]) / sz);
        if (sw > 0.0) res = fmax(res, -(sc[i] * w[i]) / sw);
        if (sz > 0.0 && sw > 0.0) res = fmax(res, fabs(z[i] * w[i]) / (sz * sw));
    }
    if (res == 0.0) res = 0.0;  /* not -0.0 */
    if (!(res <= LCP_TOL)) {  /* also a NaN from an overflow */
        if (residual) *residual = res;
        return LCP_RESIDUAL;
    }
    if (residual) *residual = res;
    /* negative roundoff, within the tolerance, clamped: impulses and separating velocities are >= 0 */
    for (int i = 0; i < m; i++) {
        if (z[i] < 0.0) z[i] = 0.0;
        if (w[i] < 0.0) w[i] = 0.0;
    }
    return LCP_OK;
}

int lcp_lemke(int m, const double *A, const double *b, double *z, double *w) {
    return lcp_solve(m, A, b, z, w, NULL);
}

const char *lcp_status_text(int status) {
    switch (status) {
    case LCP_OK: return "the LCP was solved";
    case LCP_RAY: return "Lemke's method ended on a ray: the LCP has no solution, or its matrix is not "
                         "copositive-plus (not a Delassus matrix)";
    case LCP_MAX_PIVOTS: return "Lemke's method took more pivots than its limit of 50 (m + 1)";
    case LCP_RESIDUAL: return "Lemke's method ended, but its answer does not solve the LCP to the tolerance "
                              "(an ill-conditioned Delassus matrix?)";
    case LCP_BAD_INPUT: return "the LCP is malformed: its size is outside 0..KMAX or an entry is not finite";
    default: return "unknown LCP status";
    }
}
