"""Each contact struck with its own restitution: LinearProbe (M q'' = F + W^T lambda, f = W q + c)
with four contacts of four different e, one run, impacts alone and two at once.

The contacts are made orthogonal in the kinetic metric: M diagonal and W = S Q M^(1/2) (Q
orthogonal, S diagonal) give the Delassus matrix D = W M^-1 W^T = S^2, diagonal. The impact LCP
(J.-M. Bourgeot and B. Brogliato, "Tracking control of complementarity Lagrangian systems",
International Journal of Bifurcation and Chaos 15(6), 1839-1866, 2005, eqs. 2-4)
    0 <= P  _|_  W_A v+ + e W_A v- >= 0,   v+ = v- + M^-1 W_A^T P
then falls apart into one Newton law per contact, W_j v+ = W_j v- + D_jj P_j: a struck contact
leaves at -e_j times its approach velocity with P_j = -(1 + e_j) W_j v- / D_jj, and every other
contact's normal velocity is unchanged, the simultaneous impact included. Under F = M W^-1 b the
gaps z = W q + c obey z'' = b: each is a bouncing ball of its own under the constant acceleration
b_j = -g_j, with the closed form of `bounces`.
"""
import numpy as np

from conftest import ball_impact_time
from cosim.master import simulate_plant
from test_kernel import N, probe_parameters

# per contact: the restitution, the normal pull g, and the first impact t_1 and accumulation point
# t_1 + tail that the initial gap h and normal velocity w0 are chosen for (the speed at the first
# impact V = g tail (1 - e) / (2 e), w0 = g t_1 - V, h = g t_1^2 / 2 - w0 t_1): c1 and c2 first
# struck at once with e1 != e2, no two other impacts within 3 ms, and every contact struck 3 to 7
# times before STOP, short of its accumulation (the last bounce rises 8e-5 m or more: none summed)
E = np.array([0.3, 0.7, 0.5, 0.85])
G = np.array([1.0, 4.0, 2.0, 3.0])
T1 = np.array([0.5, 0.5, 0.31, 0.23])
TAIL = np.array([1.0, 1.5, 1.17, 1.9])
SPEED = G * TAIL * (1.0 - E) / (2.0 * E)
W0 = G * T1 - SPEED
H0 = G * T1 ** 2 / 2.0 - W0 * T1
STOP = 1.45


def bounces(h, w0, g, e, stop):
    """The impacts of a ball at height h with upward velocity w0 under g, restitution e: the ball of
    ball_impact_time dropped from its apex h_a = h + w0^2 / (2 g) at t = w0 / g. Returns the impact
    times up to `stop` (the first one whatever `stop`) and the speeds sqrt(2 g h_a) e^(k-1) they
    arrive at."""
    h_apex, t_apex = h + w0 ** 2 / (2.0 * g), w0 / g
    impact = lambda k: t_apex + ball_impact_time(k, e, h_apex, g)
    assert stop < impact(np.inf), "the impacts accumulate before stop"
    n = 1
    while impact(n + 1) <= stop:
        n += 1
    k = np.arange(1, n + 1)
    return impact(k), np.sqrt(2.0 * g * h_apex) * e ** (k - 1)


def gap_state(t, h, w0, g, e, after):
    """The gap and its velocity at t, just after an impact within 1e-9 s of t if `after`, just
    before it otherwise (the impacts of different contacts are milliseconds apart)."""
    times, speeds = bounces(h, w0, g, e, t + 1e-9)
    k = np.count_nonzero(times <= t + 1e-9) if after else np.count_nonzero(times < t - 1e-9)
    if k == 0:
        return h + w0 * t - 0.5 * g * t ** 2, w0 - g * t
    s, leaving = t - times[k - 1], e * speeds[k - 1]
    return leaving * s - 0.5 * g * s ** 2, leaving - g * s


def test_each_contact_is_struck_with_its_own_restitution(open_fmu):
    """Every impact of the run at its closed-form time on the contacts the closed forms strike
    there (c1 and c2 at once at 0.5 s), and both of its rows: the gaps, the normal velocities
    before and after, Newton's law with the struck contact's own e and the impulses."""
    rng = np.random.default_rng(17)
    masses = rng.uniform(0.5, 2.0, N)
    Q = np.linalg.qr(rng.normal(size=(N, N)))[0]
    S = np.diag(rng.uniform(0.5, 2.0, N))
    M = np.diag(masses)
    W = S @ Q @ np.diag(np.sqrt(masses))
    D = W @ np.linalg.inv(M) @ W.T
    np.testing.assert_allclose(D, S @ S, atol=1e-14)       # a guard of the construction: orthogonal contacts
    F = M @ np.linalg.solve(W, -G)
    params = probe_parameters(M, W, H0, E, np.zeros(N), np.linalg.solve(W, W0))
    params.update({f"F{i + 1}": F[i] for i in range(N)})
    fmu = open_fmu("LinearProbe")
    fmu.initialize(parameters=params)
    r = simulate_plant(fmu, STOP, 0.05)

    # the impacts on each contact at the closed-form times, c1 and c2 first at once
    struck = {}
    for ev in r.events:
        assert ev.kind == "impact", f"{ev}: only impacts before {STOP} s"
        struck.setdefault(ev.t, set()).add(int(ev.contact[1:]) - 1)
    expected = {j: bounces(H0[j], W0[j], G[j], E[j], STOP) for j in range(N)}
    worst_time = 0.0
    for j in range(N):
        located = np.array(sorted(t for t, js in struck.items() if j in js))
        times, speeds = expected[j]
        assert len(located) == len(times) >= 3, (j, located, times)
        # a guard of the construction, not summed: each leaves its last impact at e^k V, rising
        # far above zeno_gap = 1e-10 m
        assert (E[j] * speeds[-1]) ** 2 / (2.0 * G[j]) > 1e5 * 1e-10
        worst_time = max(worst_time, np.abs(located - times).max())
        np.testing.assert_allclose(located, times, rtol=0, atol=1e-13)
    at_once = [t for t, js in struck.items() if len(js) > 1]
    assert len(at_once) == 1 and struck[at_once[0]] == {0, 1} and abs(at_once[0] - T1[0]) <= 1e-13

    # both rows of every impact: the state before and after against the four closed forms
    worst_row = worst_law = worst_impulse = 0.0
    for t, i in r.at_events("plant"):
        v_pre = np.array([r[f"v{k + 1}_pre"][i] for k in range(N)])
        v_post = np.array([r[f"v{k + 1}"][i] for k in range(N)])
        q = np.array([r[f"q{k + 1}"][i] for k in range(N)])
        P = np.array([r[f"impulse_c{k + 1}"][i] for k in range(N)])
        before = np.array([gap_state(t, H0[j], W0[j], G[j], E[j], after=False) for j in range(N)])
        after = np.array([gap_state(t, H0[j], W0[j], G[j], E[j], after=True) for j in range(N)])
        hit = np.array([j in struck[t] for j in range(N)])
        gaps = W @ q + H0
        row = max(np.abs(gaps - np.where(hit, 0.0, before[:, 0])).max(),
                  np.abs(W @ v_pre - before[:, 1]).max(), np.abs(W @ v_post - after[:, 1]).max())
        worst_row = max(worst_row, row)
        assert row <= 2e-13, (t, row)
        # Newton's law of each struck contact with its own e, the others untouched
        w_pre, w_post = W @ v_pre, W @ v_post
        law = np.abs(w_post - np.where(hit, -E * w_pre, w_pre)).max()
        worst_law = max(worst_law, law)
        assert law <= 5e-14, (t, law)
        impulse = np.abs(P - np.where(hit, -(1.0 + E) * w_pre / np.diag(D), 0.0)).max()
        worst_impulse = max(worst_impulse, impulse)
        assert impulse <= 5e-15, (t, impulse)
    print(f"\nimpact times off by at most {worst_time:.2e} s, rows {worst_row:.2e}, "
          f"Newton's law per contact {worst_law:.2e} m/s, impulses {worst_impulse:.2e} N s")
