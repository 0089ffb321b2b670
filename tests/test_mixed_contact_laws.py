"""Rigid and compliant contacts in one plant: LinearProbe (M q'' = F + W^T lambda, f = W q + c) with
M = diag(m), W = I and F = 0, so that each gap z_j = q_j + c_j is a body of its own, arriving at
z_j = 0 at t_j with the speed V_j (z_j = V_j (t_j - t) before): contacts 1 and 3 rigid, 2 and 4
Kelvin-Voigt. The impact counter ("impacts": one per instant at which anything is struck) and both
rows of every event against the closed forms, as FMI 2.0 (rolled back and stepped to each event:
on the row before, every output y read from its `<y>_pre` and the discrete outputs without one,
the counter among them, taken from the previous sample) and as FMI 3.0 (returning early).

- Rigid contact j, Newton's law (J.-M. Bourgeot and B. Brogliato, "Tracking control of
  complementarity Lagrangian systems", International Journal of Bifurcation and Chaos 15(6),
  1839-1866, 2005, eqs. 2-4; with W = I the Delassus matrix is diag(1/m) and the law falls apart per
  contact): it leaves at e_j V_j, z_j = e_j V_j (t - t_j), with the impulse P_j = m_j (1 + e_j) V_j.
- Compliant contact j, Kelvin-Voigt k delta + c delta' on the penetration delta = -z_j (a model
  named in Sec. 1 of B. Brogliato, "Feedback control of multibody systems with joint clearance and
  dynamic backlash: a tutorial", Multibody System Dynamics 42(3), 283-315, 2018): no impulse, the
  velocity goes on through the onset; m delta'' + c delta' + k delta = 0 from delta = 0, delta' = V,
  so with omega = sqrt(k/m), zeta = c / (2 sqrt(k m)), omega_d = omega sqrt(1 - zeta^2) and s = t - t_j,
  delta = (V / omega_d) exp(-zeta omega s) sin(omega_d s), until the force is zero (the contact ends
  where its force does) at omega_d T = atan2(2 zeta omega_d, omega (2 zeta^2 - 1)) (T = pi / omega
  undamped), then a flight at the speed -delta'(T).

Contact 3 is struck alone at 0.2137 s, contact 4 begins alone at 0.4219 s, and contacts 1 and 2 are
reached at the same instant 0.6371 s (c_j = V_j t_j): the counter goes 0, 1, 2, 3, one per instant,
the one where a compliant onset and a rigid impact coincide included.
"""
import math

import numpy as np
import pytest

from conftest import kelvin_voigt_contact
from cosim.build import fmu_path
from cosim.components import FMUComponent
from cosim.contract import CONTACT_LAWS, EventKind
from cosim.fmu import FMU
from cosim.master import Master

LAW = {law.name: law.code for law in CONTACT_LAWS}
N = 4
MASS = np.array([1.0, 1.6, 0.8, 1.25])
SPEED = np.array([1.3, 0.7, 0.9, 1.1])            # V_j, the approach speed
ARRIVAL = np.array([0.6371, 0.6371, 0.2137, 0.4219])  # t_j, off the 0.01 s grid
RIGID = np.array([True, False, True, False])
RESTITUTION = np.array([0.6, 0.5, 0.4, 0.5])       # of the rigid contacts (Kelvin-Voigt reads none)
OMEGA = 100.0                                     # both compliant contacts: a contact of about pi/100 s
ZETA = np.array([0.0, 0.0, 0.0, 0.2])             # contact 2 undamped, contact 4 damped
STIFFNESS = MASS * OMEGA ** 2
DAMPING = 2.0 * ZETA * np.sqrt(STIFFNESS * MASS)
OFFSET = SPEED * ARRIVAL                          # c_j: z_j(0) = V_j t_j, q_j(0) = 0
STOP, STEP = 0.8, 0.01
RECORD = [f"{x}{j + 1}" for x in ("q", "v", "gap_c", "impulse_c", "lambda_c") for j in range(N)] + ["impacts"]


def kelvin_voigt(j):
    """(omega_d, the contact's duration T, the speed -delta'(T) it leaves at, delta(T)) of contact j."""
    return kelvin_voigt_contact(OMEGA, ZETA[j], SPEED[j])


def gap_motion(j, t, after):
    """The closed form (z_j, z_j') at t; at the arrival t_j itself (to 1e-12 s: where it was
    located), after the impact if `after`."""
    s = t - ARRIVAL[j]
    if abs(s) <= 1e-12:
        s = 0.0
    if s < 0.0 or (s == 0.0 and not (after and RIGID[j])):
        return -SPEED[j] * s, -SPEED[j]
    if RIGID[j]:
        return RESTITUTION[j] * SPEED[j] * s, RESTITUTION[j] * SPEED[j]
    wd, T, leaving, delta_T = kelvin_voigt(j)
    if s > T:
        return -delta_T + leaving * (s - T), leaving
    decay = math.exp(-ZETA[j] * OMEGA * s)
    delta = SPEED[j] / wd * decay * math.sin(wd * s)
    delta_dot = SPEED[j] * decay * (math.cos(wd * s) - ZETA[j] * OMEGA / wd * math.sin(wd * s))
    return -delta, -delta_dot


# What the rows are held to: the flights before any compliant contact, the rigid impacts and the
# flights after them are exact to rounding (measured 5e-16 m, 6e-17 m/s); through a compliant
# contact the integrator (rtol 1e-10) leaves errors of its order in the rebound (measured 3.4e-10 m/s
# on the speed it leaves at, 4.5e-11 m on the gap by the end)
EXACT_GAP, EXACT_SPEED = 1e-14, 1e-15
INTEGRATED_GAP, INTEGRATED_SPEED = 1e-9, 5e-9


def allowed(t):
    """(gap, normal velocity) bounds per contact at t: integrated once a compliant contact began."""
    integrated = ~RIGID & (t > ARRIVAL + 1e-12)
    return np.where(integrated, INTEGRATED_GAP, EXACT_GAP), np.where(integrated, INTEGRATED_SPEED, EXACT_SPEED)


def run(fmus, fmi):
    """The plant (its FMI `fmi` FMU of the `fmus` fixture's build) through the master, both rows of
    every event recorded."""
    parameters = {}
    for j in range(N):
        i = j + 1
        parameters.update({f"M{i}{i}": MASS[j], f"c{i}": OFFSET[j], f"v{i}0": -SPEED[j], f"e{i}": RESTITUTION[j],
                           f"law{i}": LAW["rigid"] if RIGID[j] else LAW["Kelvin-Voigt"]})
        if not RIGID[j]:
            parameters.update({f"stiffness{i}": STIFFNESS[j], f"damping{i}": DAMPING[j]})
    with FMU(fmu_path(fmus["LinearProbe"].parent, "LinearProbe", fmi)) as fmu:
        master = Master({"plant": FMUComponent("plant", fmu, parameters)}, [], STEP,
                        record=[f"plant.{name}" for name in RECORD])
        return master.run(0.0, STOP)


def column(r, name):
    return r[f"plant.{name}"]


def state(r, i):
    """(gaps z = q + c, normal velocities W v = v) of row i (on the row before an impact the master
    shows the velocities before it: as FMI 2.0 from the plant's `<v>_pre` outputs)."""
    q = np.array([column(r, f"q{j + 1}")[i] for j in range(N)])
    v = np.array([column(r, f"v{j + 1}")[i] for j in range(N)])
    return q + OFFSET, v


def errors(dz, dw, gap_bound):
    """The largest |gap error| and |speed error| of the exact contacts, then of the integrated ones."""
    exact = gap_bound == EXACT_GAP
    return np.array([np.abs(dz[exact]).max(initial=0.0), np.abs(dw[exact]).max(initial=0.0),
                     np.abs(dz[~exact]).max(initial=0.0), np.abs(dw[~exact]).max(initial=0.0)])


@pytest.fixture(scope="module")
def runs(fmus):
    """FMI version -> the run (the `fmus` fixture builds LinearProbe)."""
    return {fmi: run(fmus, fmi) for fmi in (2, 3)}


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_events_at_their_closed_form_times(runs, fmi):
    """Four impact events at three instants (contacts 1 and 2 at once), each compliant contact's
    end where its Kelvin-Voigt force is zero, nothing else."""
    r = runs[fmi]
    releases = {j: ARRIVAL[j] + kelvin_voigt(j)[1] for j in range(N) if not RIGID[j]}
    expected = sorted([(ARRIVAL[j], EventKind.IMPACT, f"c{j + 1}") for j in range(N)] +
                      [(t, EventKind.DETACHED, f"c{j + 1}") for j, t in releases.items()])
    located = [(e.t, e.kind, e.contact) for e in r.events]
    assert [(kind, c) for _, kind, c in located] == [(kind, c) for _, kind, c in expected], located
    impact_error = max(abs(t - te) for (t, kind, _), (te, _, _) in zip(located, expected) if kind == EventKind.IMPACT)
    release_error = max(abs(t - te) for (t, kind, _), (te, _, _) in zip(located, expected) if kind == EventKind.DETACHED)
    # measured: 1.1e-16 s (the impacts, in closed form), 2.8e-12 s (the releases, where the
    # integrated force (rtol 1e-10) crosses zero)
    assert impact_error <= 1e-14
    assert release_error <= 3e-11
    assert located[3][0] == located[4][0], "contacts 1 and 2 struck at one instant"
    assert sum(kind == EventKind.IMPACT for _, kind, _ in located) == 4
    assert len(r.event_times("plant", EventKind.IMPACT)) == 3
    print(f"\nFMI {fmi}: impact times off by {impact_error:.1e} s, releases by {release_error:.1e} s")


@pytest.mark.parametrize("fmi", [2, 3])
def test_the_impact_counter_counts_one_per_instant(runs, fmi):
    """impacts = 0 before 0.2137 s, then 1 (a rigid impact alone), 2 from 0.4219 s (a compliant
    onset alone), 3 from 0.6371 s (a compliant onset and a rigid impact at once: one instant, one
    count), on every row after each; a compliant contact's end counts nothing."""
    # fails if the instant of a compliant onset and a rigid impact counts twice (impact() counting
    # again what settle() counted for the onset), or an onset alone counts none
    r = runs[fmi]
    count = column(r, "impacts")
    instants = np.unique(ARRIVAL)
    after = r.side >= 0                     # grid rows and the rows after events
    expected = np.searchsorted(instants, r.time[after] + 1e-12, side="right")   # the instants located to 1e-12 s
    assert np.array_equal(count[after], expected), np.c_[r.time[after], count[after], expected][count[after] != expected]
    assert count[-1] == 3 == len(instants)
    # the step of the count at each instant, from the last row before it to the row after it
    located = r.event_times("plant", EventKind.IMPACT)
    before = [int(count[np.flatnonzero(r.time < t - 1e-12)[-1]]) for t in located]
    after_it = [int(count[np.flatnonzero(r.time == t)[-1]]) for t in located]
    assert before == [0, 1, 2] and after_it == [1, 2, 3], (before, after_it)
    print(f"\nFMI {fmi}: impacts {before} -> {after_it} at {[float(t) for t in located]} s, {int(count[-1])} at the end")
    # the row before each event shows the count before it (FMI 3.0 reads it before Event Mode; an
    # FMI 2.0 record takes a discrete output there from the previous sample)
    rows_before = np.flatnonzero(r.side < 0)
    assert np.array_equal(count[rows_before], np.searchsorted(instants, r.time[rows_before] - 1e-12, side="right"))


@pytest.mark.parametrize("fmi", [2, 3])
def test_both_rows_of_every_event(runs, fmi):
    """At each event instant, the row before: every gap and normal velocity at its closed form up to
    the event; the row after: the struck rigid contacts at -e times their approach velocity with the
    impulse m (1 + e) V, a compliant contact's onset without a jump (its velocity on both rows the
    approach velocity, no impulse), the contacts not involved unchanged."""
    r = runs[fmi]
    worst = np.zeros(4)       # exact gaps, speeds; integrated gaps, speeds
    worst_law = worst_impulse = worst_gap = 0.0
    instants = sorted({e.t for e in r.events})
    assert len(instants) == 5
    for t in instants:
        rows = np.flatnonzero(r.time == t)
        assert list(r.side[rows]) == [-1, 1], (t, r.side[rows])
        before, after = rows
        z_pre, w_pre = state(r, before)
        z_post, w_post = state(r, after)
        expected_pre = np.array([gap_motion(j, t, after=False) for j in range(N)])
        expected_post = np.array([gap_motion(j, t, after=True) for j in range(N)])
        gap_bound, speed_bound = allowed(t)
        for z, w, expected in ((z_pre, w_pre, expected_pre), (z_post, w_post, expected_post)):
            worst = np.maximum(worst, errors(z - expected[:, 0], w - expected[:, 1], gap_bound))
            assert np.all(np.abs(z - expected[:, 0]) <= gap_bound), (t, z - expected[:, 0])
            assert np.all(np.abs(w - expected[:, 1]) <= speed_bound), (t, w - expected[:, 1])
        arrived = np.abs(ARRIVAL - t) <= 1e-12
        struck = arrived & RIGID
        gaps = np.array([column(r, f"gap_c{j + 1}")[after] for j in range(N)])
        worst_gap = max(worst_gap, np.abs(gaps[arrived]).max(initial=0.0))
        assert np.abs(gaps[arrived]).max(initial=0.0) <= 2e-15, (t, gaps)      # measured 1.7e-16 m
        # Newton's law on the struck rigid contacts; every other velocity goes on, the compliant
        # onsets' ones included, and exactly: the row before is the row after
        law = np.abs(w_post - np.where(struck, -RESTITUTION * w_pre, w_pre)).max()
        worst_law = max(worst_law, law)
        assert law <= 1e-15, (t, law)
        assert np.array_equal(w_post[~struck], w_pre[~struck]), (t, w_pre, w_post)
        impulses = np.array([column(r, f"impulse_c{j + 1}")[after] for j in range(N)])
        if struck.any():
            impulse = np.abs(impulses - np.where(struck, MASS * (1.0 + RESTITUTION) * SPEED, 0.0)).max()
            worst_impulse = max(worst_impulse, impulse)
            assert impulse <= 1e-15, (t, impulses)
        assert np.all(impulses[~RIGID] == 0.0), (t, impulses)
    print(f"\nFMI {fmi}: event rows off by {worst[0]:.1e} m, {worst[1]:.1e} m/s (exact), {worst[2]:.1e} m, "
          f"{worst[3]:.1e} m/s (after a compliant contact); Newton's law {worst_law:.1e} m/s, impulses "
          f"{worst_impulse:.1e} N s, the arrived gaps after {worst_gap:.1e} m")


@pytest.mark.parametrize("fmi", [2, 3])
def test_every_row_follows_the_closed_forms(runs, fmi):
    """Every recorded row (grid points inside the compliant contacts included: their penetration
    and force k delta + c delta' against the damped oscillator's closed form)."""
    r = runs[fmi]
    worst = np.zeros(4)
    worst_force = 0.0
    inside = 0
    for i, t in enumerate(r.time):
        z, w = state(r, i)
        expected = np.array([gap_motion(j, t, after=r.side[i] >= 0) for j in range(N)])
        gap_bound, speed_bound = allowed(t)
        worst = np.maximum(worst, errors(z - expected[:, 0], w - expected[:, 1], gap_bound))
        assert np.all(np.abs(z - expected[:, 0]) <= gap_bound), (t, r.side[i], z - expected[:, 0])
        assert np.all(np.abs(w - expected[:, 1]) <= speed_bound), (t, r.side[i], w - expected[:, 1])
        for j in np.flatnonzero(~RIGID):
            s = t - ARRIVAL[j]
            if r.side[i] == 0 and 0.0 < s < kelvin_voigt(j)[1]:
                inside += 1
                force = STIFFNESS[j] * -expected[j, 0] + DAMPING[j] * -expected[j, 1]
                worst_force = max(worst_force, abs(column(r, f"lambda_c{j + 1}")[i] - force) / (STIFFNESS[j] * SPEED[j] / OMEGA))
    assert inside == 5                         # 0.43, 0.44 in contact 4; 0.64, 0.65, 0.66 in contact 2
    assert worst_force <= 5e-9                 # measured 3.5e-10: the integrator's error in delta'
    print(f"\nFMI {fmi}: {len(r.time)} rows off by {worst[0]:.1e} m, {worst[1]:.1e} m/s (exact), {worst[2]:.1e} m, "
          f"{worst[3]:.1e} m/s (after a compliant contact); compliant forces by {worst_force:.1e} of k V / omega")
