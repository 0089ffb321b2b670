"""scenarios/billiard_pentagon.toml: L. Menini and A. Tornambe, "Asymptotic tracking of periodic
trajectories for a simple mechanical system subject to nonsmooth impacts", IEEE Transactions on
Automatic Control 46(7), 1122-1126, 2001, Sec. 4 / Fig. 2, N = 5, alpha = 6, t0 = -2.5.

The continuous closed loop converges to the pentagon q_dN, with an impact at every integer; an
independent scipy integration of the same closed loop (scenarios/reference/billiard_pentagon.py,
event-driven, DOP853 at 1e-12) shows it. In co-simulation that holds only if the impacts and the controller's jumps of q_d' are
communication points.
"""

import numpy as np
import pytest

from cosim.build import ROOT
from cosim.scenario import Scenario, load_module

_reference = load_module(ROOT / "scenarios" / "reference" / "billiard_pentagon.py")
closed_loop = _reference.closed_loop

SCENARIO = ROOT / "scenarios" / "billiard_pentagon.toml"


def run(variant=None, step=None, locate=None):
    sc = Scenario(SCENARIO, variant=variant, locate_events=locate)
    if step is not None:
        sc.step = step
    return sc, sc.run()


def impacts(result):
    return np.array([t for t, c, k, _ in result.events if c == "plant" and k == "impact"])


@pytest.fixture(scope="module")
def reference():
    return closed_loop()[0]


@pytest.mark.parametrize("variant", [None, "fmu"])
@pytest.mark.parametrize("step", [1e-3, 1e-2])
def test_event_located_cosimulation_tracks_to_round_off(variant, step, reference):
    sc, r = run(variant, step)
    t = impacts(r)
    assert len(t) >= 12
    assert np.max(np.abs(t[4:] - np.round(t[4:]))) < 1e-9
    after = (r.time >= 6.0) & (r.side != -1)
    assert np.max(r["controller.error"][after]) < 1e-9
    # the same impact sequence as the reference closed loop: the first (transient) impacts differ
    # by the zero-order hold of the controller over one step, the later ones are on the integers
    assert len(t) == len(reference)
    np.testing.assert_allclose(t[:3], reference[:3], atol=5 * step)
    np.testing.assert_allclose(t[4:], reference[4:], atol=1e-9)
    checks = sc.evaluate(r)
    if step == 1e-3:      # the scenario's own step: all its checks, the reference tube included
        assert all(c.passed for c in checks), [str(c) for c in checks]
    else:                 # the transient tube is sized for 1e-3; all else must hold at 1e-2 too
        assert all(c.passed for c in checks if not c.name.startswith("transient")), [str(c) for c in checks]


def test_reference_closed_loop_converges(reference):
    assert len(reference) == 12
    np.testing.assert_allclose(reference[4:], np.arange(3, 11), atol=1e-9)


def test_fixed_grid_loses_the_tracking():
    """Step 1e-2, no event location: each early impact is seen up to a step late and the error
    stays orders of magnitude above the event-located run's."""
    sc, r = run(step=1e-2, locate=False)
    assert r.rollbacks == 0
    after = (r.time >= 6.0) & (r.side != -1)
    assert np.min(r["controller.error"][after]) > 1e-5
    assert not all(c.passed for c in sc.evaluate(r))


@pytest.mark.parametrize("step", [1e-3, 1e-2])
def test_python_block_and_controller_fmu_agree(step):
    _, a = run(None, step)
    _, b = run("fmu", step)
    ta, tb = impacts(a), impacts(b)
    assert len(ta) == len(tb)
    np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-10)
    assert np.array_equal(a.time, b.time)
    # the FMU extrapolates its inputs with the plant's output derivatives over a step, the block
    # holds them: they differ in the samples taken before an event, never in what acts
    acting = a.side != -1
    for name in ("plant.x", "plant.y", "plant.vx", "plant.vy", "controller.ux", "controller.uy"):
        np.testing.assert_allclose(a[name][acting], b[name][acting], rtol=0, atol=1e-10, err_msg=name)


@pytest.mark.parametrize("variant", [None, "fmi3"])
def test_energy_jumps_only_by_the_control_work(variant):
    """The plant is elastic (e = 1, m = R = 1) and the only force on it is the controller's u, held
    over each step (the Python block, or as FMI 3.0 the C controller without output derivatives):
    from each row to the next without an event between them, the kinetic energy T = |v|^2 / 2
    changes by the work of that u, u . (q(t_j+1) - q(t_j)) exactly (v = q'); over an impact it
    does not change, on rows that really are the two sides of it: the row before shows the flight's
    velocity v(t_j) + u (t_impact - t_j) from the previous row, moving out into the circle
    (v . n > 0 at the flight's point of impact n), the row after its reflection, v.n reversed and
    v.t kept (the angle of incidence is the angle of reflection), |v| the same."""
    # failed before: both energies were read on the post-event state; now every output of the FMI
    # 2.0 row before an impact, the energy included, is its pre-impact value (<y>_pre). Fails if the
    # row before an impact shows the post-impact velocity (the master's self._row(set(), ...), the
    # kernel's v_pre taken after the impact, an FMI 3.0 snapshot not kept or taken after event
    # mode's update), if a block's output there is not the one that acted, or if an impact is not
    # elastic
    _, r = run(variant, 1e-3)
    x, y, vx, vy = (r[f"plant.{n}"] for n in ("x", "y", "vx", "vy"))
    ux, uy = r["plant.ux"], r["plant.uy"]        # what acted on the plant over the step from each row
    kinetic = 0.5 * (vx ** 2 + vy ** 2)
    # the energy output on every row, the rows before the impacts included
    energy_err = np.max(np.abs(r["plant.energy"] - kinetic))
    assert energy_err <= 4e-16
    # between events: the work of the held u over each step
    j = np.flatnonzero((r.side[:-1] != -1) & (r.side[1:] != 1))
    work = ux[j] * (x[j + 1] - x[j]) + uy[j] * (y[j + 1] - y[j])
    step_err = np.max(np.abs(kinetic[j + 1] - kinetic[j] - work))
    # over the whole run the impacts add nothing: T(end) - T(start) is the sum of the work
    total_err = abs(kinetic[-1] - kinetic[0] - np.sum(work))
    impacts = r.event_times("plant")
    assert len(impacts) == 12
    worst = dict.fromkeys(("flight", "circle", "normal", "tangent", "energy"), 0.0)
    for t in impacts:
        at = np.flatnonzero(np.abs(r.time - t) <= 1e-9)      # an impact 4e-10 s before a time event is at its point
        assert list(r.side[at]) == [-1, 1] and list(r.held[at]) == [True, False]
        before, after = at
        prev = before - 1
        assert r.side[prev] != -1 and r.time[prev] < t
        if "controller" in r.held_outputs:     # a block: the row before shows the output it held, which acted
            assert (r["controller.ux"][before], r["controller.uy"][before]) == (ux[prev], uy[prev]) == (ux[before], uy[before])
        # the flight from the previous row under the held u (m = 1), up to the impact
        tau = t - r.time[prev]
        u = np.array([ux[prev], uy[prev]])
        v_flight = np.array([vx[prev], vy[prev]]) + u * tau
        q_flight = np.array([x[prev], y[prev]]) + np.array([vx[prev], vy[prev]]) * tau + u * tau ** 2 / 2
        v_minus, v_plus = np.array([vx[before], vy[before]]), np.array([vx[after], vy[after]])
        n = q_flight / np.hypot(*q_flight)
        tangent = np.array([-n[1], n[0]])
        assert v_minus @ n > 0.6 and v_plus @ n < -0.6      # out into the circle before, back in after
        worst["flight"] = max(worst["flight"], np.max(np.abs(v_minus - v_flight)))
        worst["circle"] = max(worst["circle"], abs(np.hypot(*q_flight) - 1.0))
        worst["normal"] = max(worst["normal"], abs(v_plus @ n + v_minus @ n))
        worst["tangent"] = max(worst["tangent"], abs(v_plus @ tangent - v_minus @ tangent))
        worst["energy"] = max(worst["energy"], abs(r["plant.energy"][after] - kinetic[before]))
    print(f"\n{variant or 'block'}: energy output {energy_err:.3g} J, step work {step_err:.3g} J, run work {total_err:.3g} J; at the impacts: "
          + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()))
    # measured: the energy output 0 J off |v|^2 / 2 on every row; 1.1e-15 J a step, 4.9e-14 J over
    # the run's 12500 steps; the flight 0 (a few ulps allowed), 7.6e-15 m off the circle, 3.3e-16 m/s
    # in v.n, v.t and 3.3e-16 J in T
    assert step_err <= 2e-14 and total_err <= 5e-13
    assert worst["flight"] <= 1e-14 and worst["circle"] <= 1e-13
    assert worst["normal"] <= 1e-14 and worst["tangent"] <= 1e-14 and worst["energy"] <= 1e-14


def test_impact_and_time_event_at_an_integer_are_one_event_point():
    """Once converged, the body hits the circle within 1e-9 s of the integer where q_d' jumps:
    the master makes them one event point, so the controller sees the post-impact state and the
    new desired velocity at once (two samples at t = k: before and after, nothing between)."""
    _, r = run(None, 1e-3)
    for k in range(5, 10):
        at_k = [(c, kind) for t, c, kind, _ in r.events if abs(t - k) < 1e-9]
        assert sorted(at_k) == [("controller", "time"), ("plant", "impact")], (k, at_k)
        rows = np.flatnonzero(r.time == float(k))
        assert list(r.side[rows]) == [-1, 1]
        # after the event point the controller's error is at round-off: it saw both together
        assert r["controller.error"][rows[1]] < 1e-12
