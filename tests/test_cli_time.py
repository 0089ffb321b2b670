"""`cosim run` and `cosim check` take --stop and --step in place of the scenario's [time] stop and
step: the record ends at the given stop, on the given grid, and the bouncing ball's impacts are at
their closed-form times whatever the grid (event location); a bad value is refused in one line
with exit status 2, naming the key."""
import numpy as np
import pytest

from conftest import ball_impact_time, ball_scenario
from cosim.cli import main

E, H0, G = 0.8, 1.0, 9.81


def scenario(tmp_path):
    path = tmp_path / "ball.toml"
    path.write_text(ball_scenario(f"e = {E}, h0 = {H0}", stop=2.0, step=0.01)
                    + '[record]\nsignals = ["ball.h", "ball.v"]\n')
    return path


@pytest.mark.parametrize("stop, step", [(0.7, 0.05), (1.3, 0.13)])
def test_run_writes_the_record_to_the_given_stop_on_the_given_grid(tmp_path, fmus, stop, step):
    csv = tmp_path / "out.csv"
    assert main(["run", str(scenario(tmp_path)), "--stop", str(stop), "--step", str(step), "--csv", str(csv)]) == 0
    data = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
    t = data["time"]
    assert t[0] == 0.0 and t[-1] == stop
    impacts = t[np.flatnonzero(np.diff(t) == 0)]            # the two rows of each located impact
    expected = ball_impact_time(np.arange(1, len(impacts) + 1), E, H0, G)
    assert len(impacts) == np.sum(ball_impact_time(np.arange(1, 30), E, H0, G) < stop) >= 1
    assert np.max(np.abs(impacts - expected)) < 1e-12
    grid = t[(np.diff(t, append=np.inf) != 0) & (np.diff(t, prepend=-np.inf) != 0)]   # not an event's rows
    k = np.round(grid / step)
    assert np.max(np.abs(grid - k * step)) < 1e-12 and len(np.unique(k)) == len(k)
    assert len(grid) == round(stop / step) + 1          # stop a multiple of step here: every grid point once


def test_check_holds_with_a_shorter_stop_and_refuses_a_bad_step(tmp_path, fmus, capsys):
    path = scenario(tmp_path)
    assert main(["check", str(path), "--stop", "0.5"]) == 0
    capsys.readouterr()
    assert main(["check", str(path), "--step", "-0.01"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert "time.step = -0.01 must be a finite number of seconds > 0" in err, err
    assert main(["run", str(path), "--stop", "0"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "time.stop = 0" in err and "after time.start" in err, err
