/* Small dense linear algebra and the LCP solver of the nonsmooth kernel.
 * Matrices are row-major, sizes at most KMAX; nothing allocates. */
#ifndef COSIM_LINALG_H
#define COSIM_LINALG_H

#include "contract.h"
#define KMAX MAX_CONTACTS

/* A = L L^T in place (lower triangle holds L). Returns 0, or -1 if A is not SPD. */
int chol_factor(int n, double *A);
/* Solves L L^T x = b in place. */
void chol_solve(int n, const double *L, double *b);

/* Lemke's complementary pivoting for the LCP
 *     w = A z + b,   0 <= z  _|_  w >= 0,
 * (Cottle, Pang & Stone, The Linear Complementarity Problem, Sec. 4.4).
 * It terminates with a solution for the P-matrices (Delassus matrices of independent contacts)
 * the kernel builds. Returns 0 on success, -1 on ray termination or too many pivots. */
int lcp_lemke(int m, const double *A, const double *b, double *z, double *w);

#endif
