"""scenarios/billiard_pentagon.toml: menini-tornambe Sec. 4 / Fig. 2, N = 5, alpha = 6, t0 = -2.5.

The continuous closed loop converges to the pentagon q_dN, with an impact at every integer; an
independent scipy integration of the same closed loop (event-driven, DOP853 at 1e-12) shows
it. In co-simulation that holds only if the impacts and the controller's jumps of q_d' are
communication points.
"""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cosim.build import ROOT
from cosim.scenario import Scenario

SCENARIO = ROOT / "scenarios" / "billiard_pentagon.toml"
N, ALPHA = 5, 6.0


def run(variant=None, step=None, locate=None):
    sc = Scenario(SCENARIO, variant=variant, locate_events=locate)
    if step is not None:
        sc.step = step
    return sc, sc.run()


def impacts(result):
    return np.array([t for t, c, k in result.events if c == "plant" and k == "impact"])


def reference_closed_loop():
    """The same closed loop integrated without co-simulation: exact PD law, event-located
    impacts on |q| = 1 with the elastic reflection, the desired segment switched at integers."""
    beta, speed = 2 * math.pi / N, 2 * math.sin(math.pi / N)

    def desired(t, k):
        hd = math.pi / 2 + beta / 2 + k * beta
        vd = np.array([speed * math.cos(hd), speed * math.sin(hd)])
        return np.array([math.cos(k * beta), math.sin(k * beta)]) + vd * (t - k), vd

    def rhs(t, y, k):
        qd, vd = desired(t, k)
        u = -2 * ALPHA * (y[2:] - vd) - ALPHA ** 2 * (y[:2] - qd)
        return np.concatenate([y[2:], u])

    def gap(t, y, k):
        return 1 - y[0] ** 2 - y[1] ** 2
    gap.terminal, gap.direction = True, -1
    t, y, hits = -2.5, np.zeros(4), []
    while t < 10.0 - 1e-12:
        k = math.floor(t + 1e-12)
        sol = solve_ivp(rhs, (t, min(k + 1, 10.0)), y, args=(k,), events=gap, method="DOP853", rtol=1e-12, atol=1e-14)
        if sol.status == 1:
            t, y = sol.t_events[0][0], sol.y_events[0][0].copy()
            n = y[:2] / np.linalg.norm(y[:2])
            y[2:] -= 2 * (y[2:] @ n) * n
            hits.append(t)
        else:
            t, y = sol.t[-1], sol.y[:, -1]
    return np.array(hits)


@pytest.fixture(scope="module")
def reference():
    return reference_closed_loop()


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
    assert all(c.passed for c in sc.evaluate(r)), [str(c) for c in sc.evaluate(r)]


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


def test_energy_jumps_only_by_the_control_work():
    """The plant is elastic: across each impact the kinetic energy is unchanged (pre- and
    post-event samples at the same time)."""
    _, r = run(None, 1e-3)
    idx = np.flatnonzero(r.side == -1)
    pre, post = r["plant.energy"][idx], r["plant.energy"][idx + 1]
    assert np.all(r.time[idx] == r.time[idx + 1])
    np.testing.assert_allclose(pre, post, rtol=1e-12, atol=1e-14)
