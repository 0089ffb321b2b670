"""The kernel's LCP solver (plant_src/common/linalg.c: lcp_solve, lcp_lemke), loaded through
cosim.build.linalg_library() with ctypes:  w = A z + b,  0 <= z _|_ w >= 0.

Checked against independent answers: the brute-force enumeration of the 2^m complementary bases,
the closed forms of a point struck in a 2-D corner, and mechanics (the post-impact velocity of a
Delassus LCP is unique even where the impulses are not). The degenerate LCP is one on which
Lemke's method with a fixed tie-break (the rule before the lexicographic one) really cycles."""
import ctypes
import itertools
import re
from fractions import Fraction

import numpy as np
import pytest

from cosim.build import COMMON, linalg_library

DBL = ctypes.POINTER(ctypes.c_double)
LIB = ctypes.CDLL(str(linalg_library()))
LIB.lcp_solve.argtypes = [ctypes.c_int, DBL, DBL, DBL, DBL, DBL]
LIB.lcp_solve.restype = ctypes.c_int
LIB.lcp_lemke.argtypes = [ctypes.c_int, DBL, DBL, DBL, DBL]
LIB.lcp_lemke.restype = ctypes.c_int
LIB.lcp_status_text.argtypes = [ctypes.c_int]
LIB.lcp_status_text.restype = ctypes.c_char_p

# the status codes and the tolerance as linalg.h declares them
_HEADER = (COMMON / "linalg.h").read_text()
STATUS = {name: int(code) for name, code in re.findall(r"\b(LCP_[A-Z_]+) = (\d+)", _HEADER)}
LCP_TOL = float(re.search(r"#define LCP_TOL (\S+)", _HEADER).group(1))
OK, RAY, MAX_PIVOTS, RESIDUAL, BAD_INPUT = (STATUS[k] for k in
                                            ("LCP_OK", "LCP_RAY", "LCP_MAX_PIVOTS", "LCP_RESIDUAL", "LCP_BAD_INPUT"))


def _ptr(a):
    return a.ctypes.data_as(DBL)


def solve(A, b):
    """(status, z, w, residual) from lcp_solve."""
    A = np.ascontiguousarray(np.atleast_2d(A), dtype=float)
    b = np.ascontiguousarray(np.atleast_1d(b), dtype=float)
    m = len(b)
    z, w, res = np.full(m, np.nan), np.full(m, np.nan), np.full(1, np.nan)
    status = LIB.lcp_solve(m, _ptr(A), _ptr(b), _ptr(z), _ptr(w), _ptr(res))
    return status, z, w, res[0]


def lemke(A, b):
    """(status, z, w) from lcp_lemke, the kernel's entry point."""
    A = np.ascontiguousarray(np.atleast_2d(A), dtype=float)
    b = np.ascontiguousarray(np.atleast_1d(b), dtype=float)
    z, w = np.full(len(b), np.nan), np.full(len(b), np.nan)
    return LIB.lcp_lemke(len(b), _ptr(A), _ptr(b), _ptr(z), _ptr(w)), z, w


def brute_force(A, b, rtol=1e-9):
    """Every basic solution: for each complementary basis (z_S basic, w basic off S) with A_SS
    nonsingular, z_S = -A_SS^-1 b_S, kept if z >= 0 and w = A z + b >= 0 (to rtol of the scale).
    For a P-matrix exactly one; an LCP with a positive semidefinite A that has a solution has a
    basic one, so these give its unique w (and A z) too."""
    A, b = np.asarray(A, float), np.asarray(b, float)
    m = len(b)
    scale = max(np.abs(b).max(), 1e-300)
    found = []
    for k in range(m + 1):
        for S in itertools.combinations(range(m), k):
            S = list(S)
            z = np.zeros(m)
            if S:
                ASS = A[np.ix_(S, S)]
                if np.linalg.cond(ASS) > 1e10:
                    continue
                z[S] = np.linalg.solve(ASS, -b[S])
            w = A @ z + b
            if z.min() >= -rtol * max(scale, np.abs(z).max()) and w.min() >= -rtol * scale:
                found.append((z, w))
    return found


def assert_solves(A, b, z, w):
    """z, w from an LCP_OK: w = A z + b from the original data, z >= 0 and w >= 0 exactly (the
    roundoff is clamped), complementary to rounding."""
    A, b = np.asarray(A, float), np.asarray(b, float)
    scale = np.abs(b).max() + np.abs(A).max() * np.abs(z).max()
    np.testing.assert_allclose(w, A @ z + b, rtol=0, atol=1e-13 * scale)
    assert z.min() >= 0.0 and w.min() >= 0.0
    assert np.abs(z * w).max() <= 1e-13 * scale * max(np.abs(z).max(), 1e-300)


def delassus(M, W):
    return W @ np.linalg.solve(M, W.T)


# ---------------------------------------------------------------- P-matrices

@pytest.mark.parametrize("m", range(1, 9))
def test_random_p_matrices_match_the_brute_force_enumeration(m):
    """SPD A = G G^T + eps I (a P-matrix: the solution is unique): lcp_solve finds the one basis of
    the 2^m that the enumeration finds, whatever the units (A and b rescaled by masses and per
    contact) and lcp_lemke, the kernel's entry point, returns the same."""
    rng = np.random.default_rng(100 + m)
    for trial in range(12):
        G = rng.normal(size=(m, m))
        A = G @ G.T + 0.05 * np.eye(m)
        b = rng.normal(size=m)
        (z_ref, w_ref), = brute_force(A, b)
        status, z, w, res = solve(A, b)
        assert status == OK and res <= 1e-13
        assert_solves(A, b, z, w)
        np.testing.assert_allclose(z, z_ref, rtol=1e-9, atol=1e-11 * np.abs(z_ref).max())
        np.testing.assert_allclose(w, w_ref, rtol=1e-9, atol=1e-11 * np.abs(b).max())
        assert lemke(A, b)[0] == 0 and np.array_equal(lemke(A, b)[1], z)
        # units: A in 1/kg and b in m/s (A -> alpha A, b -> beta b) and per-contact units
        # (A -> D A D, b -> D b): z -> (beta / alpha) D^-1 z, with the same pivots
        alpha, beta = 10.0 ** rng.uniform(-6, 6), 10.0 ** rng.uniform(-6, 6)
        D = np.diag(10.0 ** rng.uniform(-3, 3, size=m))
        status2, z2, w2, res2 = solve(alpha * D @ A @ D, beta * D @ b)
        assert status2 == OK and res2 <= 1e-13
        np.testing.assert_allclose(D @ z2, beta / alpha * z, rtol=1e-11, atol=1e-13 * beta / alpha * np.abs(z).max())


def test_a_solved_lcp_without_impact_and_the_trivial_sizes():
    """b >= 0: nothing strikes, z = 0, w = b exactly, residual 0. m = 0 is solved; m beyond
    KMAX and non-finite data are refused, as lcp_lemke does too."""
    status, z, w, res = solve(np.eye(3), [0.0, 1.0, 2.0])
    assert status == OK and res == 0.0 and np.array_equal(z, np.zeros(3)) and np.array_equal(w, [0.0, 1.0, 2.0])
    res = np.full(1, np.nan)
    assert LIB.lcp_solve(0, None, None, None, None, _ptr(res)) == OK and res[0] == 0.0
    big = np.eye(17)
    assert solve(big, -np.ones(17))[0] == BAD_INPUT and lemke(big, -np.ones(17))[0] == BAD_INPUT
    status, z, w, res = solve(np.eye(2), [np.nan, -1.0])
    assert status == BAD_INPUT and res == np.inf and np.array_equal(z, [0.0, 0.0])
    assert solve([[1.0, np.inf], [0.0, 1.0]], [-1.0, -1.0])[0] == BAD_INPUT


# ---------------------------------------------------------------- dependent contacts

@pytest.mark.parametrize("copies", [2, 3])
def test_coincident_contacts_split_one_impulse_and_give_its_velocity(copies):
    """Identical rows of W (the same contact listed twice or thrice): A = W M^-1 W^T is singular
    (rank 1) and b has equal entries, so the very first ratio test is a tie. The impulses z_i >= 0
    may split any way, but their sum is the single contact's impulse
    P = -(1 + e) n v- / (n M^-1 n^T) and v+ = v- + M^-1 W^T z is its unique velocity."""
    rng = np.random.default_rng(7)
    for trial in range(20):
        G = rng.normal(size=(3, 3))
        M = G @ G.T + 0.5 * np.eye(3)
        n = rng.normal(size=3)
        v = rng.normal(size=3)
        if n @ v > 0:
            v = -v
        e = rng.uniform(0, 1)
        W = np.tile(n, (copies, 1))
        A, b = delassus(M, W), (1 + e) * W @ v
        status, z, w, res = solve(A, b)
        assert status == OK and res <= 1e-13
        assert_solves(A, b, z, w)
        P = -(1 + e) * (n @ v) / (n @ np.linalg.solve(M, n))
        assert z.sum() == pytest.approx(P, rel=1e-12)
        v_plus = v + np.linalg.solve(M, W.T @ z)
        np.testing.assert_allclose(v_plus, v + np.linalg.solve(M, n) * P, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(n @ v_plus, -e * (n @ v), atol=1e-12)   # Newton's law on the contact
        np.testing.assert_allclose(w, 0.0, atol=1e-12)
    # separating: no impulse at all
    status, z, w, _ = solve(np.ones((copies, copies)), np.full(copies, 0.5))
    assert status == OK and np.array_equal(z, np.zeros(copies)) and np.array_equal(w, np.full(copies, 0.5))


def test_an_lcp_with_a_segment_of_solutions():
    """A point mass (M = diag(1, 2)) in a corner of three walls with normals (1, 0), (0, 1) and
    (1, 1)/sqrt 2, struck at v- = (-1, -1) with e = 0.5: all three contacts act, W^T z =
    -(1 + e) M v- = (1.5, 3) leaves the segment z3 in [0, 1.5 sqrt 2], z1 = 1.5 - z3/sqrt 2,
    z2 = 3 - z3/sqrt 2 of solutions. The answer must be one of them; w = 0 and v+ = -e v- =
    (0.5, 0.5) are the unique ones."""
    M = np.diag([1.0, 2.0])
    W = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0] / np.sqrt(2)])
    v, e = np.array([-1.0, -1.0]), 0.5
    A, b = delassus(M, W), (1 + e) * W @ v
    ends = brute_force(A, b)
    assert len({tuple(np.round(z, 9)) for z, _ in ends}) >= 2          # truly more than one solution
    status, z, w, res = solve(A, b)
    assert status == OK and res <= 1e-13
    assert_solves(A, b, z, w)
    np.testing.assert_allclose(W.T @ z, [1.5, 3.0], rtol=1e-12)          # on the segment
    assert -1e-12 <= z[2] <= 1.5 * np.sqrt(2) + 1e-12
    np.testing.assert_allclose(w, 0.0, atol=1e-12)
    np.testing.assert_allclose(v + np.linalg.solve(M, W.T @ z), -e * v, rtol=1e-12)


def test_a_rank_deficient_delassus_matrix_gives_the_unique_velocity():
    """Three contacts on a 2-DOF body (A = W M^-1 W^T of rank 2) struck from random velocities:
    w and v+ = v- + M^-1 W^T z agree with every basic solution the enumeration finds (the impact
    LCP always has one: v+ = -e v- is feasible)."""
    rng = np.random.default_rng(11)
    checked_all_three = 0
    for trial in range(60):
        G = rng.normal(size=(2, 2))
        M = G @ G.T + 0.2 * np.eye(2)
        angles = rng.uniform(0, 2 * np.pi, size=3)
        W = np.c_[np.cos(angles), np.sin(angles)]
        v, e = rng.normal(size=2), rng.uniform(0, 1)
        A, b = delassus(M, W), (1 + e) * W @ v
        assert np.linalg.matrix_rank(A) == 2
        status, z, w, res = solve(A, b)
        assert status == OK and res <= 1e-12, (trial, status, res)
        assert_solves(A, b, z, w)
        v_plus = v + np.linalg.solve(M, W.T @ z)
        refs = brute_force(A, b)
        assert refs
        for z_ref, w_ref in refs:
            np.testing.assert_allclose(w, w_ref, atol=1e-9 * np.abs(b).max())
            np.testing.assert_allclose(v_plus, v + np.linalg.solve(M, W.T @ z_ref), atol=1e-9 * np.abs(v).max())
        checked_all_three += np.count_nonzero(z) == 2 and np.count_nonzero(w < 1e-12) == 3
    # the case of three contacts closing with two impulses, where the enumeration has several answers
    assert checked_all_three >= 1


# ---------------------------------------------------------------- a point in a 2-D corner

def corner(alpha):
    """Normals into the wedge between the floor (normal (0, 1)) and a wall at angle alpha."""
    return np.array([[0.0, 1.0], [np.sin(alpha), -np.cos(alpha)]])


@pytest.mark.parametrize("alpha_deg", [90.0, 60.0, 120.0, 20.0])
@pytest.mark.parametrize("e", [0.0, 0.7, 1.0])
def test_a_point_struck_on_both_walls_of_a_corner(alpha_deg, e):
    """Both walls at once: with v- = -M^-1 N^T (a, c), a, c > 0, both act and the closed form is
    z = (1 + e) (a, c), v+ = -e v- (Newton's law on both, N invertible), for orthogonal and
    non-orthogonal walls and a mass matrix that is not isotropic."""
    N = corner(np.radians(alpha_deg))
    for M in (np.eye(2) * 2.5, np.array([[2.0, 0.3], [0.3, 0.5]])):
        for a, c in ((1.0, 1.0), (0.3, 2.0), (1e-3, 1.0)):
            v = -np.linalg.solve(M, N.T @ [a, c])
            A, b = delassus(M, N), (1 + e) * N @ v
            status, z, w, res = solve(A, b)
            assert status == OK and res <= 1e-13
            assert_solves(A, b, z, w)
            np.testing.assert_allclose(z, (1 + e) * np.array([a, c]), rtol=0, atol=1e-12 * (1 + e) * max(a, c))
            np.testing.assert_allclose(v + np.linalg.solve(M, N.T @ z), -e * v, rtol=0, atol=1e-12 * np.abs(v).max())


@pytest.mark.parametrize("alpha_deg", [90.0, 120.0])
def test_a_point_in_a_corner_struck_on_one_wall(alpha_deg):
    """Only the floor is approached; the wall is not (n2 v- >= 0 and it stays so): z = (P, 0),
    P = -(1 + e) n1 v- / (n1 M^-1 n1^T), for the orthogonal corner (decoupled: the other velocity
    component is untouched) and an obtuse one."""
    N, M, e = corner(np.radians(alpha_deg)), np.diag([1.5, 0.8]), 0.6
    v = np.array([0.7, -1.0])
    assert N[1] @ v >= 0
    A, b = delassus(M, N), (1 + e) * N @ v
    status, z, w, res = solve(A, b)
    assert status == OK and res <= 1e-13
    P = -(1 + e) * (N[0] @ v) / (N[0] @ np.linalg.solve(M, N[0]))
    np.testing.assert_allclose(z, [P, 0.0], rtol=1e-12)
    v_plus = v + np.linalg.solve(M, N.T @ z)
    np.testing.assert_allclose(v_plus, [0.7, e * 1.0], rtol=1e-12)
    assert w[1] > 0 and w[0] == pytest.approx(0.0, abs=1e-12)


# ---------------------------------------------------------------- degeneracy

def _lemke_exact(A, b, lexicographic=False, first_tie_last=False, z0_on_ties=True, max_pivots=100):
    """Lemke's method in exact arithmetic (so the ties are real). With the defaults, the
    tie-break the solver had before the lexicographic rule: the first pivot and the ratio test's
    ties go to the first row, but to z0 when it ties. `lexicographic` breaks the ratio test's ties
    by the rows of B^-1 / t, `first_tie_last` sends the first pivot's tie to the last row, and
    `z0_on_ties=False` drops the preference for z0. Returns ('cycle', k) when a basis repeats
    after k pivots, ('solved', z), ('ray', None) or ('max', None)."""
    m = len(b)
    art, rhs = 2 * m, 2 * m + 1
    T = [[Fraction(int(i == j)) for j in range(m)] + [Fraction(-A[i][j]) for j in range(m)]
         + [Fraction(-1), Fraction(b[i])] for i in range(m)]
    basis = list(range(m))

    def pivot(row, col):
        T[row] = [x / T[row][col] for x in T[row]]
        for i in range(m):
            if i != row and T[i][col] != 0:
                f = T[i][col]
                T[i] = [x - f * y for x, y in zip(T[i], T[row])]

    r = min(range(m), key=lambda i: (b[i], -i if first_tie_last else i))
    pivot(r, art)
    leaving, basis[r], seen = r, art, set()
    for k in range(max_pivots):
        state = (tuple(basis), leaving)
        if state in seen:
            return "cycle", k
        seen.add(state)
        col = leaving + m if leaving < m else leaving - m
        rows = [i for i in range(m) if T[i][col] > 0]
        if not rows:
            return "ray", None
        best = min(T[i][rhs] / T[i][col] for i in rows)
        tied = [i for i in rows if T[i][rhs] / T[i][col] == best]
        if z0_on_ties and any(basis[i] == art for i in tied):
            row = next(i for i in tied if basis[i] == art)
        elif lexicographic:
            row = min(tied, key=lambda i: [T[i][j] / T[i][col] for j in range(m)])
        else:
            row = tied[0]
        pivot(row, col)
        leaving, basis[row] = basis[row], col
        if leaving == art:
            z = [Fraction(0)] * m
            for i, var in enumerate(basis):
                if m <= var < 2 * m:
                    z[var - m] = T[i][rhs]
            return "solved", z
    return "max", None


LEX = dict(lexicographic=True, first_tie_last=True)   # the rule of linalg.c

# a P-matrix (every principal minor > 0; unit diagonal, so the solver's scaling is exact) and a b
# with two exact zeros: ties in the ratio test at every pivot; the fixed tie-break goes round a
# cycle of 6 bases for ever. Unique solution z = (1/7, 13/35, 0, 3/5, 4/7).
CYCLING_A = [[1, -2, -1, 1, 0], [0, 1, -2, 2, -1], [1, 2, 1, 0, 0], [0, -2, 1, 1, 2], [2, 2, -2, -1, 1]]
CYCLING_B = [0, -1, 0, -1, -1]
CYCLING_Z = [1 / 7, 13 / 35, 0, 3 / 5, 4 / 7]
# another P-matrix on which the fixed rule cycles, from the tie of the first pivot (b all -1)
CYCLING_A2 = [[1, 2, -2, 0, 0], [-2, 1, -1, 2, 0], [2, 1, 3, 2, 0], [2, -2, -2, 1, -2], [2, -2, -1, 2, 1]]
CYCLING_B2 = [-1, -1, -1, -1, 1]
CYCLING_Z2 = [7 / 17, 5 / 17, 0, 13 / 17, 0]


@pytest.mark.parametrize("A, b, z_exact", [(CYCLING_A, CYCLING_B, CYCLING_Z), (CYCLING_A2, CYCLING_B2, CYCLING_Z2)])
def test_a_degenerate_lcp_that_cycles_under_a_fixed_tie_break_is_solved(A, b, z_exact):
    """The lexicographic minimum-ratio rule solves a degenerate LCP on which Lemke's method with a
    fixed tie-break revisits a basis and never ends."""
    An = np.array(A, float)
    assert all(np.linalg.det(An[np.ix_(S, S)]) > 0 for k in range(1, 6) for S in itertools.combinations(range(5), k))
    assert _lemke_exact(A, b)[0] == "cycle"
    assert _lemke_exact(A, b, **LEX) == ("solved", [Fraction(x).limit_denominator(100) for x in z_exact])
    (z_ref, _), = brute_force(An, b)
    np.testing.assert_allclose(z_ref, z_exact, atol=1e-14)
    status, z, w, res = solve(An, b)
    assert status == OK and res <= 1e-14
    assert_solves(An, b, z, w)
    np.testing.assert_allclose(z, z_exact, atol=1e-14)
    assert lemke(An, b)[0] == 0


def test_the_first_pivot_and_z0_break_their_ties_as_the_lexicographic_rule_needs():
    """Two parts of the rule that a solver may get wrong while still being 'lexicographic':
    the first pivot's tie (min b_i reached several times) must go to the last of those rows, or
    the rows of [b | B^-1] do not start lexicographically positive and the method can still
    cycle; and a tie that includes z0's row must go to it, or z0 may stay basic at level 0 and
    the method end on a ray although its point solves the LCP. Both LCPs have solutions, which
    lcp_solve finds."""
    A1, b1 = [[1, -1, 0, 2], [-1, 1, -1, 0], [0, 2, 1, 0], [2, -2, 1, 1]], [-1, -1, -1, -1]
    assert _lemke_exact(A1, b1, lexicographic=True, first_tie_last=False)[0] == "cycle"
    A2, b2 = [[1, 0, 2], [-1, 1, -1], [2, -1, 1]], [-1, -1, 0]
    assert _lemke_exact(A2, b2, z0_on_ties=False, **LEX)[0] == "ray"
    for A, b in ((A1, b1), (A2, b2)):
        kind, z_exact = _lemke_exact(A, b, **LEX)
        assert kind == "solved"
        status, z, w, res = solve(np.array(A, float), b)
        assert status == OK and res <= 1e-15
        assert_solves(np.array(A, float), b, z, w)
        np.testing.assert_allclose(z, [float(x) for x in z_exact], atol=1e-15)


def test_degenerate_zeros_in_b_with_a_diagonal_matrix():
    """b with several exact zeros and equal negative entries (every ratio of the first pivots
    ties): z_i = -b_i / a_i on the negative entries, 0 elsewhere."""
    a = np.array([2.0, 1.0, 4.0, 1.0, 0.5, 3.0])
    b = np.array([0.0, -1.0, 0.0, -1.0, -1.0, 0.0])
    status, z, w, res = solve(np.diag(a), b)
    assert status == OK and res <= 1e-15
    np.testing.assert_allclose(z, np.maximum(-b, 0) / a, rtol=1e-15)
    np.testing.assert_allclose(w, np.maximum(b, 0), atol=1e-15)


# ---------------------------------------------------------------- failures

@pytest.mark.parametrize("A, b", [([[-1.0]], [-1.0]), ([[0.0]], [-1.0]),
                                  ([[1.0, -1.0], [-1.0, 1.0]], [-1.0, -1.0]),
                                  ([[1.0, 2.0], [-3.0, -1.0]], [-1.0, -1.0])])
def test_an_lcp_without_solution_ends_on_a_ray(A, b):
    """w = -z - 1 < 0 for every z >= 0, w = -1 with z = 0 free of effect, two opposed contacts
    whose w sum to -2 (positive semidefinite: Lemke's ray proves there is no solution), and
    one with w_2 = -3 z_1 - z_2 - 1 < 0: LCP_RAY, z = 0, w = b, no residual; lcp_lemke fails alike."""
    status, z, w, res = solve(A, b)
    assert status == RAY and res == np.inf
    assert np.array_equal(z, np.zeros(len(b))) and np.array_equal(w, b)
    assert lemke(A, b)[0] == RAY


def test_status_texts_are_distinct_sentences():
    texts = {code: LIB.lcp_status_text(code).decode() for code in STATUS.values()}
    assert len(set(texts.values())) == len(STATUS) == 5
    assert "ray" in texts[RAY] and "pivots" in texts[MAX_PIVOTS] and "tolerance" in texts[RESIDUAL]
    assert LIB.lcp_status_text(99).decode() == "unknown LCP status"


# ---------------------------------------------------------------- the residual check

def _residual_by_hand_1x1(a, b):
    """The scaled residual of a single contact, by the operations lcp_solve does (linalg.h):
    d = 1/sqrt(a), As = d a d, bs = d b; Lemke's two pivots give zs = -bs / As; z = zs d,
    w = b + a z from the original data; sb = |bs|, sz = |zs|, sw = max(sb, sqrt(sb As sz));
    residual = max(-zs/sz, -d w/sw, |z w|/(sz sw), 0)."""
    d = 1.0 / np.sqrt(a)
    As, bs = (d * a) * d, d * b
    z = ((-bs) / As) * d
    w = b + a * z
    sb, sz = abs(bs), abs(z / d)
    sw = max(sb, np.sqrt(sb * As * sz))
    return z, w, max(0.0, -(z / d) / sz, -(d * w) / sw, abs(z * w) / (sz * sw))


@pytest.mark.parametrize("a, b", [(7.0, -1.0), (0.1, -1.0), (2.5, -3.3), (4.0, -2.0)])
def test_the_residual_of_a_single_contact_computed_by_hand(a, b):
    """Double-precision rounding leaves w = a z + b at +2.2e-16 (7, -1: the complementarity term
    counts), at -1.1e-16 (0.1, -1: the feasibility term counts, and w comes back clamped to 0),
    at +4.4e-16, or exactly 0 (4, -2): *residual is that number exactly. (It follows the IEEE
    operations of linalg.c as build.py compiles it, without contracted multiply-adds.)"""
    z_hand, w_hand, res_hand = _residual_by_hand_1x1(a, b)
    status, z, w, res = solve([[a]], [b])
    assert status == OK
    assert z[0] == z_hand and w[0] == max(w_hand, 0.0)
    assert res == res_hand
    assert (res > 0) == (w_hand != 0)
    assert res <= LCP_TOL


def test_a_sound_ill_conditioned_answer_passes_the_check():
    """A point pushed into a thin wedge (normals nearly opposite, A = [[1, -(1 - d)], [-(1 - d), 1]],
    d = 1e-10): z = -A^-1 b ~ 1e10 for b ~ 1, right to ~1e-10, but the rounding of w = A z + b
    is ~1e-6 of b. The check's scale sqrt(|b| |A| |z|) accepts it, with a residual below LCP_TOL
    though far above that of a well-conditioned LCP; against |b| alone (the residual times
    sqrt(|A| |z| / |b|)) it would have been refused."""
    d = 1e-10
    A = np.array([[1.0, -(1 - d)], [-(1 - d), 1.0]])
    b = np.array([-1.0, -1.1])
    z_exact = -np.linalg.solve(A, b)
    status, z, w, res = solve(A, b)
    assert status == OK and 1e-14 < res <= 0.1 * LCP_TOL
    np.testing.assert_allclose(z, z_exact, rtol=1e-9)
    assert np.abs(w).max() <= 1e-5 * np.abs(b).max()
    assert res * np.sqrt(np.abs(z).max() / np.abs(b).max()) > LCP_TOL


def test_an_answer_made_of_roundoff_fails_the_check():
    """Five contacts on a 3-DOF body (A = W W^T, rank 3) with a b that admits no z >= 0 with
    A z + b >= 0 (shown by the linear program below): Lemke's method pivots on a rounding error
    (~7e-13 where the exact entry is 0) and ends with z ~ 1e16 that misses w >= 0 by the size of b.
    lcp_solve must say LCP_RESIDUAL, hand back that answer as it is, and set *residual to the
    check recomputed here from it; the old lcp_lemke reported it as a solution."""
    from scipy.optimize import linprog
    W = np.array([[0.3, 1.4, 0.9], [1.4, -0.4, -3.3], [-0.4, 0.7, -0.4], [-0.3, -0.9, 0.3], [-0.7, -0.4, 1.0]])
    A, b = W @ W.T, np.array([1.1, -2.4, -0.9, 1.1, -1.0])
    # max t subject to A z + b >= t, z >= 0: t* < 0 means the LCP is infeasible
    lp = linprog(np.r_[np.zeros(5), -1.0], A_ub=np.c_[-A, np.ones(5)], b_ub=b, bounds=[(0, None)] * 5 + [(None, 10)])
    assert lp.status == 0 and -lp.fun < -0.1
    status, z, w, res = solve(A, b)
    assert status == RESIDUAL
    np.testing.assert_allclose(w, A @ z + b, rtol=0, atol=1e-15 * np.abs(A).max() * np.abs(z).max())
    d = 1 / np.sqrt(np.diag(A))
    zs, ws, bs = z / d, d * w, d * b
    sz, sb, sa = np.abs(zs).max(), np.abs(bs).max(), np.abs(d[:, None] * A * d).max()
    sw = max(sb, np.sqrt(sb * sa * sz))
    expected = max(0.0, (-zs / sz).max(), (-ws / sw).max(), (np.abs(z * w) / (sz * sw)).max())
    assert res == pytest.approx(expected, rel=1e-12) and res > LCP_TOL
    assert lemke(A, b)[0] == RESIDUAL
