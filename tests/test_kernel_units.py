"""The kernel's tolerances do not depend on the units of the plant.

The issue: "Tolerances independent of units: a test runs BouncingBall and TwoLinkArm in scaled
units (lengths x1e3, and x1e-3) and gets the same event times." The kernel's thresholds are
relative (kernel.h): velocities against gap_tol / VEL_TIME, forces against each contact's own
scale, times against 1 + |t|; gap_tol and zeno_gap are parameters in the unit of the gaps.

Scaling every length by s: BouncingBall's g (m/s^2), h0, v0 (m/s), gap_tol, zeno_gap and atol (its
states are lengths) by s, the force F (N) by s; TwoLinkArm's l1, l2, x_w, g, gap_tol, zeno_gap by
s, the inertias I1, I2 (kg m^2) by s^2, the torques (N m) by s^2; its states are angles, so atol
and the start angles stay. Then every equation of motion is the same one in other units: the
events must come at the same times, the states be the same up to the factor of their unit.

With s a power of two every product by s is exact, so any threshold that did not scale would show
as a difference; they are bit for bit the same. With s = 1e3 or 1e-3 the scaled parameters are
rounded, and the event times agree to what a change of one ulp in one parameter gives.
"""
import math

import numpy as np
import pytest

from cosim.contract import KERNEL_PARAMETERS
from cosim.master import simulate_plant

KERNEL = {name: value for name, value, *_ in KERNEL_PARAMETERS}
# far scales too: at 2^+-10 no velocity or force of the runs comes near an absolute threshold of
# the kernel (a mutation making vel_tol or the multiplier monitor absolute passes there and fails
# at 2^-20 and beyond)
EXACT_SCALES = [2.0 ** 10, 2.0 ** -10, 2.0 ** 30, 2.0 ** -30, 2.0 ** 40, 2.0 ** -40]
DECIMAL_SCALES = [1e3, 1e-3]


def ball_params(s, e=0.8):
    return {"e": e, "g": 9.81 * s, "h0": 1.0 * s, "v0": 0.0, "gap_tol": KERNEL["gap_tol"] * s,
            "zeno_gap": KERNEL["zeno_gap"] * s, "atol": KERNEL["atol"] * s}


def arm_params(s):
    """TwoLinkArm's defaults with the wall (x_w = 0.75 m), zero torques: it falls onto the ground
    and against the wall, 31 + 29 impacts, until both contacts close (2.08 s)."""
    return {"l1": 0.5 * s, "l2": 0.5 * s, "I1": 1.0 * s * s, "I2": 1.0 * s * s, "g": 9.8 * s, "x_w": 0.75 * s,
            "wall": True, "gap_tol": KERNEL["gap_tol"] * s, "zeno_gap": KERNEL["zeno_gap"] * s}


# per plant: its parameters at scale s, the horizon, and the final values with the power of s
# their unit carries (angles 0, lengths 1, forces 1, energies 2)
PLANTS = {
    "BouncingBall": (ball_params, 6.0, {"h": 1, "v": 1, "lambda": 1, "energy": 2}),
    "TwoLinkArm": (arm_params, 4.0, {"theta1": 0, "theta2": 0, "omega1": 0, "omega2": 0, "x": 1, "y": 1,
                                     "lambda": 1, "lambda_wall": 1, "energy": 2}),
}


def run(open_fmu, name, params, stop):
    """Events (t, kind, contact) of a run with event location, and the final values."""
    fmu = open_fmu(name)
    fmu.initialize(parameters=params)
    r = simulate_plant(fmu, stop, 0.01)
    events = [(e.t, str(e.kind), e.contact) for e in r.events if e.kind != "start"]
    return events, {n: np.array(r[n]) for n in PLANTS[name][2]}


@pytest.fixture(scope="module")
def unscaled(fmus):
    from cosim.fmu import FMU
    out = {}
    for name, (params, stop, _) in PLANTS.items():
        with FMU(fmus[name]) as fmu:
            fmu.initialize(parameters=params(1.0))
            r = simulate_plant(fmu, stop, 0.01)
            out[name] = ([(e.t, str(e.kind), e.contact) for e in r.events if e.kind != "start"],
                         {n: np.array(r[n]) for n in PLANTS[name][2]})
    return out


def test_the_unscaled_runs_are_worth_comparing(unscaled):
    # guards: the reference runs have what the comparison needs: the ball's 52 impacts (the first
    # k with h0 e^(2k) < zeno_gap) and the closing at the accumulation; the arm's impacts on both
    # the ground and the wall, and both contacts closed at the end
    ball, _ = unscaled["BouncingBall"]
    assert sum(k == "impact" for _, k, _ in ball) == math.ceil(math.log(1e-10) / (2 * math.log(0.8))) == 52
    assert [k for _, k, _ in ball][-1] == "contact closed"
    arm, final = unscaled["TwoLinkArm"]
    kinds = [(k, c) for _, k, c in arm]
    assert kinds.count(("impact", "ground")) >= 10 and kinds.count(("impact", "wall")) >= 10
    assert ("contact closed", "ground") in kinds and ("contact closed", "wall") in kinds
    assert final["lambda"][-1] > 0 and final["lambda_wall"][-1] > 0


def scaled_and_unscaled(open_fmu, unscaled, name, s):
    """The run of `name` in units scaled by s, the unscaled run, and the powers of s of its values."""
    params, stop, powers = PLANTS[name]
    events, final = run(open_fmu, name, params(s), stop)
    return events, final, *unscaled[name], powers


@pytest.mark.parametrize("s", EXACT_SCALES)
@pytest.mark.parametrize("name", list(PLANTS))
def test_power_of_two_units_give_the_same_run_bit_for_bit(open_fmu, unscaled, name, s):
    # guards: every threshold of the kernel scales with the unit (none is an absolute number of
    # metres, newtons or metres per second): with s = 2^+-10 all arithmetic is exact, so the event
    # times and the final state (angles as they are, lengths / s, forces / s, energies / s^2) are
    # equal to the last bit
    events, final, ref_events, ref_final, powers = scaled_and_unscaled(open_fmu, unscaled, name, s)
    assert events == ref_events
    for n, p in powers.items():          # the whole sampled trajectory, not only its rest state
        assert np.array_equal(final[n] / s ** p, ref_final[n]), n


@pytest.mark.parametrize("s", DECIMAL_SCALES)
@pytest.mark.parametrize("name", list(PLANTS))
def test_decimal_units_give_the_same_event_times(open_fmu, unscaled, name, s):
    # guards: the test, lengths x1e3 and x1e-3: the same events in the same order, the
    # times to 1e-12 s for the ball (reached: 1.3e-13; 8.4e-13 at 292b00a, whose longer flight
    # steps round more) and to 5e-11 s for the arm (reached: 1.7e-11, what a change of one ulp in
    # l1 or g at s = 1 gives as well: its accumulations amplify the rounding of the scaled
    # parameters); the arm's first 15 events, before its first accumulation, to 2e-13 s (5.6e-14)
    events, final, ref_events, ref_final, powers = scaled_and_unscaled(open_fmu, unscaled, name, s)
    assert [(k, c) for _, k, c in events] == [(k, c) for _, k, c in ref_events]
    dt = np.abs(np.array([t for t, *_ in events]) - np.array([t for t, *_ in ref_events]))
    if name == "BouncingBall":
        assert dt.max() <= 1e-12, dt.max()
    else:
        assert dt.max() <= 5e-11 and dt[:15].max() <= 2e-13, (dt.max(), dt[:15].max())
    # the whole sampled trajectories (measured: 2.4e-13 ball, 1.2e-11 arm, relative to their range)
    for n, p in powers.items():
        ref = ref_final[n]
        assert len(final[n]) == len(ref), n
        err = np.max(np.abs(final[n] / s ** p - ref)) / (1.0 + np.max(np.abs(ref)))
        assert err <= 1e-10, (n, err)


def test_a_length_threshold_left_unscaled_changes_the_run(open_fmu, unscaled):
    # guards: that the comparisons above can fail: zeno_gap left at 1e-10 while the lengths are
    # in millimetres (s = 1e3) is a threshold 1000 times finer, and the ball's accumulation is
    # summed only after ceil(log(1e-13) / (2 log 0.8)) = 68 impacts instead of 52
    p = ball_params(1e3)
    p["zeno_gap"] = KERNEL["zeno_gap"]
    events, _ = run(open_fmu, "BouncingBall", p, 6.0)
    impacts = sum(k == "impact" for _, k, _ in events)
    assert impacts == math.ceil(math.log(1e-13) / (2 * math.log(0.8))) == 68
    assert impacts != sum(k == "impact" for _, k, _ in unscaled["BouncingBall"][0])


@pytest.mark.parametrize("s", [1.0] + EXACT_SCALES + DECIMAL_SCALES)
def test_lift_off_under_a_ramp_does_not_depend_on_units(open_fmu, s):
    # guards: the force thresholds (FORCE_CLOSED_REL, FORCE_MONITOR_REL against the contact's own
    # scale): a ball resting on the floor lifted by F = k t (k = 20 N/s scaled by s) detaches at
    # t_l = m g / k = 0.4905 s in every unit (to 1e-12 s; bit for bit with s = 2^+-10 against
    # s = 1), with lambda = m g - F before and h = k (t - t_l)^3 / (6 m) after, lengths / s
    m, g, k = 1.0, 9.81, 20.0
    fmu = open_fmu("BouncingBall")
    p = ball_params(s, e=0.5)
    p["h0"] = 0.0
    fmu.initialize(parameters=p)
    assert fmu.get("in_contact")
    fmu.set("F", 0.0)
    fmu.set_input_derivative("F", 1, k * s)
    r = simulate_plant(fmu, 1.0, 0.01, outputs=["h", "lambda", "in_contact"])
    detached = [e.t for e in r.events if e.kind == "detachment"]
    t_l = m * g / k
    assert len(detached) == 1 and abs(detached[0] - t_l) < 1e-12
    if s in EXACT_SCALES:
        fmu1 = open_fmu("BouncingBall")
        p1 = ball_params(1.0, e=0.5)
        p1["h0"] = 0.0
        fmu1.initialize(parameters=p1)
        fmu1.set("F", 0.0)
        fmu1.set_input_derivative("F", 1, k)
        r1 = simulate_plant(fmu1, 1.0, 0.01, outputs=["h", "lambda"])
        assert [e.t for e in r1.events if e.kind == "detachment"] == detached
        assert np.array_equal(r1["h"], r["h"] / s) and np.array_equal(r1["lambda"], r["lambda"] / s)
    before, after = r.time < t_l - 1e-9, r.time > t_l + 1e-9
    np.testing.assert_allclose(r["lambda"][before] / s, m * g - k * r.time[before], rtol=0, atol=1e-12)
    np.testing.assert_allclose(r["h"][after] / s, k * (r.time[after] - t_l) ** 3 / (6 * m), rtol=1e-9, atol=1e-13)
    assert not np.any(r["in_contact"][after])
