"""The checks of the arm's scenarios (J.-M. Bourgeot and B. Brogliato, "Tracking control of
complementarity Lagrangian systems", International Journal of Bifurcation and Chaos 15(6),
1839-1866, 2005) judge the plant, and see what the gap checks cannot:
  - the circle the tracking checks compare the plant's end effector with, scenarios/reference/
    arm_circle.csv and arm_circle_lifted.csv, is the closed form x_d = xc + r cos(2 pi t/P),
    y_d = yc + r sin(2 pi t/P) of the scenarios (controllers/arm_pdplus.py), not a recorded run;
  - an accumulation with extra impacts, from the plant itself (a smaller zeno_gap simulates more
    of the tail, a larger restitution bounces more), fails the impact count of
    arm_transition_pdplus.toml while "the end effector never sinks into the ground" still holds.
"""
import math

import numpy as np
import pytest

from cosim.build import ROOT
from cosim.scenario import Scenario, load_module

TRANSITION = ROOT / "scenarios" / "arm_transition_pdplus.toml"
COUNT = "the transition hits the ground: an accumulation of 23 located impacts, no more"
GAP = "the end effector never sinks into the ground"


@pytest.mark.parametrize("name, yc", [("arm_circle.csv", 0.0), ("arm_circle_lifted.csv", 0.3)])
def test_the_circle_references_are_the_closed_form(name, yc):
    law = load_module(ROOT / "controllers" / "arm_pdplus.py").ArmPDPlus.parameters
    ref = np.genfromtxt(ROOT / "scenarios" / "reference" / name, delimiter=",", names=True, deletechars="")
    t = ref["time"]
    w = 2 * math.pi / law["P"]
    assert t[0] == 0.0 and np.allclose(np.diff(t), 0.01, rtol=0, atol=1e-12) and t[-1] >= 10.0
    np.testing.assert_allclose(ref["arm.x"], law["xc"] + law["r"] * np.cos(w * t), rtol=0, atol=1e-15)
    np.testing.assert_allclose(ref["arm.y"], yc + law["r"] * np.sin(w * t), rtol=0, atol=1e-15)
    # linear interpolation between rows 0.01 s apart is exact to r w^2 (0.01 s)^2 / 8 = 4.9e-7 m,
    # 400 times below the tightest tolerance that reads it (2e-4 m, arm_free_pdplus.toml's slotine_li)
    assert law["r"] * w ** 2 * 0.01 ** 2 / 8 < 5e-7


def _checks(overrides=None):
    sc = Scenario(TRANSITION, overrides=overrides)
    r = sc.run()
    return {c.name.split(" (")[0]: c for c in sc.evaluate(r)}, r


def test_extra_impacts_fail_the_count_where_the_gap_check_holds(fmus):
    checks, r = _checks()
    assert all(c.passed for c in checks.values()), [str(c) for c in checks.values()]
    for arm, impacts in (({"zeno_gap": 1e-11}, 26), ({"en": 0.75}, 28)):
        checks, r = _checks({"arm": arm})
        n = len(r.event_times("arm", "impact"))
        print(f"{arm}: {n} impacts; {checks[COUNT]}")
        assert n == impacts
        assert not checks[COUNT].passed
        assert checks[GAP].passed and r["arm.y"].min() > -1e-15
