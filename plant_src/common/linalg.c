#include <math.h>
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

/* Tableau columns: w (0..m-1), z (m..2m-1), artificial z0 (2m), right-hand side (2m+1). */
#define TCOLS (2 * KMAX + 2)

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

static int lemke(int m, const double *A, const double *b, double *z, double *w);

/* Scales A to a unit diagonal first, so that the pivot tolerances are relative (a Delassus
 * matrix is in 1/kg: a heavy or a light plant must be solved alike). */
int lcp_lemke(int m, const double *A, const double *b, double *z, double *w) {
    if (m < 0 || m > KMAX) return -1;
    double sc[KMAX], As[KMAX * KMAX], bs[KMAX];
    for (int i = 0; i < m; i++) sc[i] = A[i * m + i] > 0.0 ? 1.0 / sqrt(A[i * m + i]) : 1.0;
    for (int i = 0; i < m; i++) {
        bs[i] = sc[i] * b[i];
        for (int j = 0; j < m; j++) As[i * m + j] = sc[i] * A[i * m + j] * sc[j];
    }
    if (lemke(m, As, bs, z, w) != 0) return -1;
    for (int i = 0; i < m; i++) z[i] *= sc[i];
    for (int i = 0; i < m; i++) {
        double s = b[i];
        for (int j = 0; j < m; j++) s += A[i * m + j] * z[j];
        w[i] = s;
    }
    return 0;
}

static int lemke(int m, const double *A, const double *b, double *z, double *w) {
    double T[KMAX][TCOLS];
    int basis[KMAX];
    int rhs = 2 * m + 1, art = 2 * m;
    int r = 0;
    for (int i = 0; i < m; i++) z[i] = 0.0;
    for (int i = 1; i < m; i++) if (b[i] < b[r]) r = i;
    if (m == 0 || b[r] >= 0.0) {
        for (int i = 0; i < m; i++) w[i] = b[i];
        return 0;
    }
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
        int row = -1;
        double best = INFINITY;
        for (int i = 0; i < m; i++) {
            if (T[i][entering] <= 1e-13) continue;
            double ratio = T[i][rhs] / T[i][entering];
            /* ties go to the artificial variable so that the method ends as soon as it can */
            if (ratio < best - 1e-15 || (ratio <= best + 1e-15 && basis[i] == art)) {
                best = ratio;
                row = i;
            }
        }
        if (row < 0) return -1;
        pivot(m, T, row, entering);
        leaving = basis[row];
        basis[row] = entering;
        if (leaving == art) {
            for (int i = 0; i < m; i++)
                if (basis[i] >= m && basis[i] < 2 * m) z[basis[i] - m] = T[i][rhs];
            for (int i = 0; i < m; i++) {
                double s = b[i];
                for (int j = 0; j < m; j++) s += A[i * m + j] * z[j];
                w[i] = s;
            }
            return 0;
        }
    }
    return -1;
}
