"""Impact Poincare maps of juggling systems (brogliato-zavalario-2000-juggling-control.txt).

- :func:`restitution_matrix`: Newton's law on one face in the kinetic metric (the corrected
  eq. 10), q'+ = E q'-, E = I - (1+e) M^-1 grad_h grad_h^T / (grad_h^T M^-1 grad_h).
- :func:`juggler2d_restitution`: E of the two DOF juggler with alpha = 0 and Y locked, in the
  coordinates (x, y, theta); at the origin E = diag(1, -e, 1) (text after eq. 34).
- :func:`juggler2d_flight_time` and :func:`juggler2d_map`: the partial impact Poincare map,
  eqs. (32)-(34): from the ball's pre-impact velocity at impact k, the bar's angular velocity
  theta'(k) (the fictitious input) and the abscissa x*(k+1) of the next impact, the flight time
  Delta_k* (33) and the ball's pre-impact velocity at impact k+1 (34).
- :func:`lemma3_matrices`: A* and B* of Lemma 3, eq. (36) (with the corrected B*, in M1^-1), and
  :func:`controllable`, the rank test of the pair (A*, B*) with python-control.
- :func:`juggler1d_map`: eq. (29), the 1-DOF juggler's map, which eq. (36) reduces to.
- :func:`lemma7_robot_velocity`: eq. (45) (with its missing leading minus sign), the robot's
  pre-impact velocity that gives the object a desired post-impact velocity; for the 1-DOF
  juggler it is eq. (23).
"""
from __future__ import annotations

import math

import control
import numpy as np

from .contract import MAX_CONTACTS


def restitution_matrix(M, grad_h, e: float) -> np.ndarray:
    """E with q'+ = E q'- for an impact on the face with gradient grad_h (Newton's law)."""
    M = np.atleast_2d(np.asarray(M, dtype=float))
    w = np.asarray(grad_h, dtype=float).reshape(-1)
    Minv_w = np.linalg.solve(M, w)
    return np.eye(len(w)) - (1 + e) * np.outer(Minv_w, w) / (w @ Minv_w)


def juggler2d_gradient(x: float, y: float, theta: float, Y: float = 0.0, alpha: float = 0.0) -> np.ndarray:
    """grad of h = (y - Y) cos(theta + alpha) - x sin(theta + alpha) in (x, y, theta), eq. (9)."""
    phi = theta + alpha
    return np.array([-math.sin(phi), math.cos(phi), -(y - Y) * math.sin(phi) - x * math.cos(phi)])


def juggler2d_restitution(x, y, theta, m1, I2, e, Y=0.0, alpha=0.0) -> np.ndarray:
    """E of the two DOF juggler with Y locked, coordinates (x, y, theta)."""
    return restitution_matrix(np.diag([m1, m1, I2]), juggler2d_gradient(x, y, theta, Y, alpha), e)


def bar_angle(x: float, y: float, Y: float = 0.0) -> float:
    """The angle theta of the flat bar through (0, Y) that passes through (x, y): h = 0 in (9)."""
    return math.atan2(y - Y, x) if x >= 0 else math.atan2(-(y - Y), -x)


def juggler2d_post_impact(ball_pre, theta_dot, x, y, m1, I2, e, Y=0.0):
    """The ball's and the bar's velocities after the impact at (x, y) on the flat bar."""
    E = juggler2d_restitution(x, y, bar_angle(x, y, Y), m1, I2, e, Y)
    return E @ np.array([ball_pre[0], ball_pre[1], theta_dot])


def juggler2d_flight_time(ball_post, x: float, x_next: float) -> float:
    """Delta_k* of eq. (33): the time the ball takes to reach the abscissa x*(k+1)."""
    return (x_next - x) / ball_post[0]


def juggler2d_map(ball_pre, theta_dot, x, y, x_next, m1, I2, e, g=9.81, Y=0.0):
    """Eq. (34): (x'(k+1), y'(k+1)) before impact k+1, y(k+1) and Delta_k*."""
    post = juggler2d_post_impact(ball_pre, theta_dot, x, y, m1, I2, e, Y)
    d = juggler2d_flight_time(post, x, x_next)
    return np.array([post[0], post[1] - g * d]), y + post[1] * d - g * d * d / 2, d


def lemma3_matrices(M1, M2, grad1, grad2, e: float) -> tuple[np.ndarray, np.ndarray]:
    """A* = I - (1+e) curlyM1, B* = -(1+e) M1^-1 grad1 Mbar grad2^T of Lemma 3, eq. (36), with
    curlyM1 = M1^-1 grad1 Mbar grad1^T and Mbar = ((grad1^T M1^-1 grad1) + (grad2^T M2^-1 grad2))^-1."""
    M1, g1, g2, Mbar, curly = _lemma3_parts(M1, M2, grad1, grad2)
    A = np.eye(M1.shape[0]) - (1 + e) * curly
    B = -(1 + e) * np.linalg.solve(M1, g1 @ Mbar @ g2.T)
    return A, B


def _lemma3_parts(M1, M2, grad1, grad2):
    M1, M2 = np.atleast_2d(M1).astype(float), np.atleast_2d(M2).astype(float)
    g1 = np.asarray(grad1, dtype=float).reshape(M1.shape[0], -1)
    g2 = np.asarray(grad2, dtype=float).reshape(M2.shape[0], -1)
    Mbar = np.linalg.inv(g1.T @ np.linalg.solve(M1, g1) + g2.T @ np.linalg.solve(M2, g2))
    return M1, g1, g2, Mbar, np.linalg.solve(M1, g1) @ Mbar @ g1.T


def lemma7_robot_velocity(M1, M2, grad1, grad2, e, q1_post_wanted, q1_pre):
    """q2'*(t_k-) = -(grad1 Mbar grad2^T)^+ M1/(1+e) [q1'*(k) + ((1+e) curlyM1 - I) q1'(t_k-)],
    eq. (45) with eta = 0: the robot velocity before the impact that makes the object leave it
    with q1'*(k)."""
    M1, g1, g2, Mbar, curly = _lemma3_parts(M1, M2, grad1, grad2)
    coupling = g1 @ Mbar @ g2.T
    if np.linalg.matrix_rank(coupling) < coupling.shape[0]:
        raise ValueError(f"Lemma 7 needs grad1 Mbar grad2^T of full row rank ({coupling.shape[0]}); it has rank "
                         f"{np.linalg.matrix_rank(coupling)}: no robot velocity gives every object velocity")
    rhs = M1 @ (np.atleast_1d(q1_post_wanted) + ((1 + e) * curly - np.eye(M1.shape[0])) @ np.atleast_1d(q1_pre)) / (1 + e)
    return -np.linalg.pinv(coupling) @ rhs


def controllable(A, B) -> tuple[bool, int]:
    """Kalman's rank test of (A, B) (python-control's ctrb): (controllable, rank)."""
    rank = int(np.linalg.matrix_rank(control.ctrb(np.atleast_2d(A), np.atleast_2d(B))))
    return rank == np.atleast_2d(A).shape[0], rank


def juggler1d_map(v1_pre, v2_pre, m1, m2, e):
    """Eq. (29), second line at an impact: y1'(t_k+) = (m-e)/(1+m) y1'- + (1+e)/(1+m) y2'-."""
    m = m1 / m2
    return (m - e) / (1 + m) * v1_pre + (1 + e) / (1 + m) * v2_pre


# ---------------------------------------------------------------- linear jugglers
# brogliato-mabrouk-zavalario-2006-linear-jugglers.txt: M1 q1'' = A1^T lambda, M2 q2'' = E u + A2^T
# lambda, 0 <= A q + B _|_ lambda >= 0, Moreau's impact law (eqs. 2-4).

_LEMKE = None


LCP_MAX = MAX_CONTACTS                         # KMAX of the C kernel


def lcp(Mat, q) -> tuple[np.ndarray, np.ndarray]:
    """w = Mat z + q, 0 <= z _|_ w >= 0, by the kernel's own Lemke solver (plant_src/common/linalg.c,
    built as a shared library): the analyses and the FMUs solve their LCPs alike."""
    global _LEMKE
    if _LEMKE is None:
        import ctypes
        from .build import linalg_library
        lib = ctypes.CDLL(str(linalg_library()))
        fn = lib.lcp_lemke
        dbl = ctypes.POINTER(ctypes.c_double)
        fn.argtypes = [ctypes.c_int, dbl, dbl, dbl, dbl]
        fn.restype = ctypes.c_int
        _LEMKE = fn
    import ctypes
    Mat = np.ascontiguousarray(np.atleast_2d(Mat), dtype=float)
    q = np.ascontiguousarray(np.atleast_1d(q), dtype=float)
    if q.ndim != 1 or Mat.shape != (len(q), len(q)):
        raise ValueError(f"lcp: Mat must be square of the size of q: Mat is {Mat.shape[0]}x{Mat.shape[1]}, "
                         f"q has {q.size} entries")
    if not 1 <= len(q) <= LCP_MAX:
        raise ValueError(f"lcp: {len(q)} complementarity pairs; the kernel's solver takes 1 to {LCP_MAX} "
                         f"(KMAX in plant_src/common/linalg.h)")
    if not (np.isfinite(Mat).all() and np.isfinite(q).all()):
        raise ValueError("lcp: Mat and q must be finite (got NaN or inf)")
    z, w = np.zeros(len(q)), np.zeros(len(q))
    ptr = lambda a: a.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    if _LEMKE(len(q), ptr(Mat), ptr(q), ptr(z), ptr(w)) != 0:
        raise ValueError("the LCP has no solution (Lemke's method ended on a ray)")
    return z, w


def moreau_impact(M, A, e: float, v_pre, i: int, affine: bool = False) -> tuple[np.ndarray, float]:
    """Eq. (4), a simple impact on constraint i: (q'+, p). If A^i q'- < 0,
    q'+ = q'- - (1 + e) (A^i q'-) / (A^i M^-1 A^iT) M^-1 A^iT and p = -(1 + e) A^i q'- / (A^i M^-1 A^iT)
    >= 0; otherwise nothing jumps (p = 0). With `affine`, the first formula whatever the sign: the
    affine branch that planners invert (they check the approach afterwards)."""
    M, A, v = np.atleast_2d(M).astype(float), np.atleast_2d(A).astype(float), np.asarray(v_pre, dtype=float)
    a = A[i]
    w = a @ v
    if w >= 0 and not affine:
        return v.copy(), 0.0
    Minv_a = np.linalg.solve(M, a)
    p = -(1 + e) * w / (a @ Minv_a)
    return v + p * Minv_a, p


def backlash_impact(v_object, v_robot, m1, m2, e):
    """The object's velocity after the robot strikes it (Ex. 1, eq. 4): the same formula for both
    walls, v+ = v + (1 + e) m2/(m1 + m2) (v_robot - v); the left wall (constraint 1) needs
    v_robot > v, the right one (constraint 2) v_robot < v."""
    return v_object + (1 + e) * m2 / (m1 + m2) * (v_robot - v_object)


def backlash_robot_velocity(v_object, v_wanted, m1, m2, e):
    """The robot's pre-impact velocity that gives the object v_wanted (inverse of backlash_impact)."""
    return v_object + (v_wanted - v_object) * (m1 + m2) / ((1 + e) * m2)


def backlash_reachable(q, v, a, b, constraint: int) -> bool:
    """App. B/C: (a, b) is reached from (q, v) in one impact on `constraint` iff the object gets
    to a by flying (a on the side of its motion, or a = q) and b is on the side the wall pushes:
    b < v for the right wall (2), b > v for the left wall (1). An object in motion cannot be
    struck again where it is at once: the robot's force is bounded (no impulsive control)."""
    ahead = (a - q) * v > 0 or (a == q and v == 0)      # a flight of positive duration gets there
    return ahead and (b < v if constraint == 2 else b > v)


def backlash_lcp(v, b, m1, m2, e, constraint: int) -> tuple[float, float]:
    """(robot velocity x*, multiplier mu) of the least-squares problem of App. B (51) for the
    velocity part: min 1/2 (k x + (1 - k) v - b)^2 subject to the approach s (v - x) >= 0
    (s = 1 right wall, -1 left wall), k = (1 + e) m2/(m1 + m2). Its KKT conditions are the LCP
    w = mu / k^2 + s (v - b) / k, 0 <= mu _|_ w >= 0, solved by the kernel's Lemke; then
    x* = (b - (1 - k) v - s mu / k) / k."""
    k = (1 + e) * m2 / (m1 + m2)
    s = 1.0 if constraint == 2 else -1.0
    mu, _ = lcp([[1.0 / k ** 2]], [s * (v - b) / k])
    return (b - (1 - k) * v - s * mu[0] / k) / k, float(mu[0])


def backlash_reachable_lcp(v, b, m1, m2, e, constraint: int) -> bool:
    """The velocity part of App. B's KKT conditions (51) as an LCP in the multiplier mu of the
    approach condition, solved by the kernel's Lemke: the object's post-impact velocity b is
    reachable iff mu = 0 (the unconstrained least-squares robot velocity strikes, i.e. approaches).
    min 1/2 (k x + (1 - k) v - b)^2 over the robot velocity x, s (v - x) >= 0 (s = 1 for the right
    wall, -1 for the left), k = (1 + e) m2/(m1 + m2): LCP  w = mu / k^2 + s (v - b) / k."""
    return backlash_lcp(v, b, m1, m2, e, constraint)[1] == 0.0 and b != v


def backlash_plan(q, v, a, b, away: float = 0.5, tau: float = 0.2, tol: float = 1e-9):
    """At most three impacts (Lemma 7; two suffice with both walls) taking the object from (q, v),
    just after an impact, to the position a with the post-impact velocity b:
    [(constraint, position, velocity after)]. One impact when a is ahead of the object (or it is
    at a at rest); otherwise it is first turned towards a with the speed `away`, after flying `tau`
    seconds, then struck at a (the detour of App. C). Positions within `tol` (relative) are one:
    an object located at a by an event a rounding error past it is at a, not a flight of 1e-15 s
    short of it."""
    def wall(v_from, v_to):
        return 2 if v_to < v_from else 1
    if abs(a - q) <= tol * max(1.0, abs(a)):
        q = a
    if a == q and b == v:
        return []
    if (a - q) * v > 0 or (a == q and v == 0):
        if b != v:
            return [(wall(v, b), a, b)]
        # a is ahead but b is the velocity it has: strike it on the way, and at a back to b
        mid = q + (a - q) / 2
        return [(wall(v, 2 * v), mid, 2 * v), (wall(2 * v, b), a, b)]
    q_turn = q + v * tau
    sign = 1.0 if a > q_turn else -1.0
    turn = sign * (away if abs(sign * away - b) > 1e-9 and sign * away != v else 2 * away)
    return [(wall(v, turn), q_turn, turn), (wall(turn, b), a, b)]


def backlash_run_plan(q, v, plan, m1, m2, e):
    """The object's state after each planned impact, from the flight and impact maps alone, with the
    robot's pre-impact velocity of each impact; checks that each impact is reachable (flight
    forward in time, the wall approaching)."""
    states = []
    for constraint, a, b in plan:
        if not backlash_reachable(q, v, a, b, constraint):
            raise ValueError(f"impact at {a} with velocity {b} is not reachable from ({q}, {v}) on constraint {constraint}")
        v_robot = backlash_robot_velocity(v, b, m1, m2, e)
        q, v = a, backlash_impact(v, v_robot, m1, m2, e)
        states.append((q, v, v_robot))
    return states


def impact_sequence(M, A, e, v_object, robot_pre, sequence, n_object, affine: bool = False):
    """The object's velocity after a sequence of simple impacts (eqs. 7-14): at impact k the
    constraint sequence[k] is struck with the robot's pre-impact velocity robot_pre[k] (the
    robot's velocities are inputs, x4 of the paper); the object keeps its velocity in between."""
    v1 = np.asarray(v_object, dtype=float)
    for i, v2 in zip(sequence, robot_pre):
        post, _ = moreau_impact(M, A, e, np.concatenate([v1, np.asarray(v2, dtype=float)]), i, affine)
        v1 = post[:n_object]
    return v1


def plate_pusher_eq19(theta1: float, theta2: float, e: float) -> np.ndarray:
    """Eq. (19): d v_3+ / d x4 for Ex. 2 with m1 = m2 = m3 = 1, the sequence i(2) = 2 (plate 2),
    i(3) = 1 (plate 1), x4 = (zeta1'(2), zeta2'(2), zeta1'(3), zeta2'(3))."""
    k = (1 + e) / 2
    n1, n2 = np.array([math.cos(theta1), math.sin(theta1)]), np.array([math.cos(theta2), math.sin(theta2)])
    return np.column_stack([np.zeros(2), k * n2 - k * k * (n1 @ n2) * n1, k * n1, np.zeros(2)])


def plate_pusher_matrices(theta1, theta2, m1=1.0, m2=1.0, m3=1.0, L1=0.0, L2=0.0):
    """M, A, B of Ex. 2 in the coordinates (x, y, zeta1, zeta2)."""
    A = np.array([[math.cos(theta1), math.sin(theta1), -1.0, 0.0], [math.cos(theta2), math.sin(theta2), 0.0, -1.0]])
    B = np.array([L1 * math.cos(theta1), -L2 * math.cos(theta2)])
    return np.diag([m3, m3, m1, m2]), A, B


def backlash_reachable_samples(q, v, m1, m2, e, samples: int = 3000, seed: int = 0) -> dict:
    """The points Fig. 4 draws for one initial state (q, v): {1: (a, b), 2: (a, b)} reached in one
    impact on each wall from random flight times and approaching robot velocities, forward through
    the flight and impact maps, and {"two": (a, b)} random targets the planner reaches in two
    impacts (the detour of App. C)."""
    rng = np.random.default_rng(seed)
    points = {}
    for wall in (2, 1):
        dt = rng.exponential(1.0, samples)
        v_rob = v + (1 if wall == 1 else -1) * rng.exponential(1.5, samples)
        points[wall] = (q + v * dt, backlash_impact(v, v_rob, m1, m2, e))
    two = [(a, b) for a, b in zip(rng.normal(q, 2.0, samples), rng.normal(v, 2.0, samples))
           if len(backlash_plan(q, v, a, b)) == 2]
    points["two"] = tuple(np.array(two).T) if two else (np.array([]), np.array([]))
    return points


def plot_backlash_reachable(q, v, m1, m2, e, path, samples: int = 3000, seed: int = 0):
    """Fig. 4 of the paper for one initial state (q, v): the one-impact reachable quadrants of the
    right wall (b < v) and the left wall (b > v) on the side of the motion, and the points reached
    in two impacts (backlash_reachable_samples)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    points = backlash_reachable_samples(q, v, m1, m2, e, samples, seed)
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    for wall, colour in ((2, "tab:blue"), (1, "tab:orange")):
        ax.plot(*points[wall], ".", ms=1.5, color=colour,
                label=f"one impact, {'left' if wall == 1 else 'right'} wall (constraint {wall})")
    if len(points["two"][0]):
        ax.plot(*points["two"], ".", ms=1.5, color="0.6", label="two impacts (App. C's detour)")
    ax.plot([q], [v], "k*", ms=10)
    ax.annotate("  (q1, v1+)", (q, v), fontsize=8)
    ax.axhline(v, color="k", lw=0.6)
    ax.axvline(q, color="k", lw=0.6)
    ax.set_xlabel("position at the next impact q1")
    ax.set_ylabel("post-impact velocity v+")
    ax.set_title(f"Impacting pair, reachable sets (m1 = {m1}, m2 = {m2}, e = {e})", fontsize=10)
    ax.legend(fontsize=7, loc="lower left", markerscale=6)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _between(lo: float, hi: float, step: float = 0.5) -> float:
    """A point strictly inside the open interval (lo, hi), either end possibly infinite."""
    if lo == -np.inf and hi == np.inf:
        return 0.0
    if lo == -np.inf:
        return hi - step
    if hi == np.inf:
        return lo + step
    return 0.5 * (lo + hi)


def backlash_sequence_witness(q, v, a, b, walls, dwell: float = 0.1):
    """Problem 1 for the impacting pair and a given sequence of struck walls (i(2), ..., i(n)),
    written as its constrained equations (Lemma 1): flight velocities v_0 = v, v_1, ..., v_{n-1}
    with v_j > v_{j-1} for a left wall (1), v_j < v_{j-1} for a right wall (2) (the approach
    condition through the impact law, which reaches any velocity on that side), v_n = b, and
    flight times dt_j > 0 with q + sum_j v_j dt_j = a. Returns a witness [(dt_j, v_{j+1})] or None.

    Exact. Backwards, the velocities from which the rest of the sequence still ends on b form an
    open half-line B_j; forwards, any velocity on the wall's side of the last one is reachable. A
    sequence is feasible iff v lies in B_0 and the flights can carry the displacement: some flight
    can have the sign of a - q (both signs, on two flights, when a = q and v != 0)."""
    n = len(walls)
    disp = a - q
    back = [None] * n                          # B_j as (lo, hi), j = 0 .. n-1
    lo, hi = (-np.inf, b) if walls[-1] == 1 else (b, np.inf)
    back[n - 1] = (lo, hi)
    for j in range(n - 2, -1, -1):
        lo, hi = (-np.inf, back[j + 1][1]) if walls[j] == 1 else (back[j + 1][0], np.inf)
        back[j] = (lo, hi)
    if not back[0][0] < v < back[0][1]:
        return None

    def build(signs):                          # signs: {flight j: wanted sign of v_j}
        vel = [v]
        for j in range(1, n):
            lo, hi = (vel[-1], np.inf) if walls[j - 1] == 1 else (-np.inf, vel[-1])
            lo, hi = max(lo, back[j][0]), min(hi, back[j][1])
            if j in signs:
                lo, hi = (max(lo, 0.0), hi) if signs[j] > 0 else (lo, min(hi, 0.0))
            if not lo < hi:
                return None
            vel.append(_between(lo, hi))
        return vel

    def flights(vel, movers):
        others = [j for j in range(n) if j not in movers]
        for d in (dwell, dwell * 1e-2, dwell * 1e-4):
            rest = disp - sum(vel[j] * d for j in others)
            dt = [d] * n
            if len(movers) == 1:
                (m,) = movers
                dt[m] = rest / vel[m]
            else:                              # a = q: one positive and one negative flight
                p, m = movers
                dt[p] = 1.0
                dt[m] = (rest - vel[p]) / vel[m]
            if all(x > 0 for x in dt):
                return dt
        return None

    if disp != 0:
        sign = 1.0 if disp > 0 else -1.0
        options = [({}, [0])] if v * sign > 0 else []
        options += [({j: sign}, [j]) for j in range(1, n)]
    elif v == 0 and n == 1:
        options = [({}, [])]
    else:
        options = [({j: 1.0, k: -1.0}, [j, k]) for j in range(n) for k in range(n) if j != k]
    for signs, movers in options:
        wanted = {j: s for j, s in signs.items() if j > 0}
        if 0 in signs and signs[0] * v <= 0:
            continue
        vel = build(wanted)
        if vel is None:
            continue
        if not movers:
            return [(dwell, b)] if disp == 0 else None
        dt = flights(vel, movers)
        if dt is not None:
            return list(zip(dt, vel[1:] + [b]))
    return None


def backlash_reachable_in(q, v, a, b, max_impacts: int = 3):
    """The impact sequences of at most max_impacts impacts (the m^(n-1) sequences of Lemma 1 for
    each n) whose constrained equations have a solution."""
    import itertools
    found = []
    for n in range(1, max_impacts + 1):
        for walls in itertools.product((1, 2), repeat=n):
            if backlash_sequence_witness(q, v, a, b, walls) is not None:
                found.append(walls)
    return found
