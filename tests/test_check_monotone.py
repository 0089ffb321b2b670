"""The `monotone` check: a bouncing ball against its closed form (the fall h = h0 - g t^2/2, the
impact at t1 = sqrt(2 h0 / g), Newton's law v+ = -e v-, the next impact at t1 (1 + 2e)), its
window, and the one-line errors of a bad check table. Its bound on hand-made records (a step of
exactly tol holds, the next double beyond fails) is in tests/test_checks.py with the other kinds'."""
import json
import math
import re

import numpy as np
import pytest

from cosim.scenario import ScenarioError
from conftest import ball_scenario, cli, write_scenario

G, H0, E = 9.81, 1.0, 0.5          # the BouncingBall's g, and the h0 and e given below
T1 = np.sqrt(2 * H0 / G)           # first impact
V1 = G * T1                        # speed just before it
T2 = T1 * (1 + 2 * E)              # second impact: a flight of 2 e v1 / g

BALL = ball_scenario("h0 = 1.0, e = 0.5")


def toml_table(keys: dict) -> str:
    return "".join(f"{k} = {'nan' if isinstance(v, float) and math.isnan(v) else json.dumps(v)}\n"
                   for k, v in keys.items())


def monotone(signal, direction, tol, **window):
    return '[[checks]]\nkind = "monotone"\n' + toml_table(dict(signal=signal, direction=direction, tol=tol, **window))


def worst_step(detail, direction):
    """(size, first row, second row) of the violation a failed check names: a "fall" breaks a
    non-decreasing signal, a "rise" a non-increasing one."""
    against = {"non-decreasing": "fall", "non-increasing": "rise"}[direction]
    m = re.search(rf"largest {against} (\S+) .* \(rows (\d+) -> (\d+)\)", detail)
    assert m, detail
    return m.group(1), int(m.group(2)), int(m.group(3))


def test_the_fall_is_non_increasing_and_its_largest_drop_is_the_last_grid_step(tmp_path, fmus):
    """Before the impact h falls: non-increasing with tol = 0. Read as non-decreasing, the worst
    violation is the last drop of the window, h(0.44) - h(0.45) = g (0.45^2 - 0.44^2) / 2."""
    sc = write_scenario(tmp_path, BALL + monotone("ball.h", "non-increasing", 0.0, before=0.45)
                        + monotone("ball.h", "non-decreasing", 0.0, before=0.45))
    r = sc.run()
    falls, rises = sc.evaluate(r)
    assert falls.passed and "is non-increasing over 46 samples" in falls.detail, falls.detail
    assert not rises.passed
    size, r0, r1 = worst_step(rises.detail, "non-decreasing")
    t0, t1 = r.time[r0], r.time[r1]
    assert abs(t0 - 0.44) < 1e-15 and abs(t1 - 0.45) < 1e-15
    drop = r["ball.h"][r0] - r["ball.h"][r1]
    assert abs(drop - G * (t1 ** 2 - t0 ** 2) / 2) < 1e-15
    assert size == f"{drop:.6e}"


@pytest.mark.parametrize("after, t_jump, jump", [(0.0, T1, (1 + E) * V1), (0.45, T1, (1 + E) * V1),
                                                 (0.46, T2, (1 + E) * E * V1)])
def test_the_velocity_jump_at_an_impact_is_the_worst_rise_and_the_window_picks_the_impact(tmp_path, fmus, after,
                                                                                         t_jump, jump):
    """v falls in flight (v' = -g) and jumps by (1 + e) v- at an impact: the worst rise is across
    the two rows of the first impact in the window, v- = -v1 (first), -e v1 (second)."""
    sc = write_scenario(tmp_path, BALL + monotone("ball.v", "non-increasing", 1.0, after=after))
    r = sc.run()
    (check,) = sc.evaluate(r)
    assert not check.passed
    size, r0, r1 = worst_step(check.detail, "non-increasing")
    assert r1 == r0 + 1 and (r.side[r0], r.side[r1]) == (-1, 1), "both rows of the event"
    assert abs(r.time[r0] - t_jump) < 1e-14 and r.time[r1] == r.time[r0]
    rise = r["ball.v"][r1] - r["ball.v"][r0]
    assert abs(rise - jump) < 1e-13
    assert size == f"{rise:.6e}" and f"at the event at t = {r.time[r1]:.12g} s" in check.detail


def test_a_window_between_impacts_is_non_increasing(tmp_path, fmus):
    """From after the first impact to before the second, v = e v1 - g (t - t1): every step -g dt."""
    sc = write_scenario(tmp_path, BALL + monotone("ball.v", "non-increasing", 0.0, after=0.46, before=0.90))
    (check,) = sc.evaluate(sc.run())
    assert check.passed and "over 45 samples" in check.detail, check.detail


BAD = [
    ({"direction": "decreasing"}, ["checks[0].direction = 'decreasing'", "valid: 'non-increasing', 'non-decreasing'"]),
    ({"direction": 5}, ["'checks[0].direction' = 5", "must be of type str"]),
    ({"tol": -0.001}, ["checks[0].tol = -0.001", "finite number >= 0", "unit of ball.h"]),
    ({"tol": float("nan")}, ["checks[0].tol = nan", "finite number >= 0"]),
    ({"tol": None}, ["'checks[0].tol' is required"]),
    ({"direction": None}, ["'checks[0].direction' is required"]),
    ({"signal": "ball.v"}, ["checks[0] uses 'ball.v'", "does not record"]),
    ({"window": 1.0}, ["unknown key 'checks[0].window'", "after, before"]),
]


@pytest.mark.parametrize("change, words", BAD)
def test_a_bad_monotone_table_is_one_line_naming_the_file_the_check_the_key_and_the_choices(tmp_path, fmus,
                                                                                             change, words):
    keys = {"signal": "ball.h", "direction": "non-increasing", "tol": 0.0, **change}
    table = toml_table({k: v for k, v in keys.items() if v is not None})
    text = BALL + '[record]\nsignals = ["ball.h"]\n[[checks]]\nkind = "monotone"\n' + table
    with pytest.raises(ScenarioError) as err:
        write_scenario(tmp_path, text).master()
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 's.toml'}: ") and "\n" not in msg, msg
    for w in words:
        assert w in msg, msg


def test_the_command_line_says_the_bad_direction_in_one_line(tmp_path, fmus):
    path = tmp_path / "s.toml"
    path.write_text(BALL + monotone("ball.h", "downward", 0.0))
    p = cli("check", str(path), timeout=60)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip().count("\n") == 0 and "checks[0].direction = 'downward'" in p.stderr, p.stderr
