"""The regression suite: every scenario file, with each of its variants, loads, runs, and every
one of its [[checks]] holds (what `cosim regress` does)."""
import pytest

from cosim.build import ROOT
from cosim.scenario import Scenario

CASES = [(p.name, v) for p in sorted((ROOT / "scenarios").glob("*.toml")) for v in [None] + Scenario(p).variants]


@pytest.mark.parametrize("name, variant", CASES, ids=[f"{n}-{v or 'base'}" for n, v in CASES])
def test_scenario_checks_hold(fmus, name, variant):
    sc = Scenario(ROOT / "scenarios" / name, variant=variant)
    assert sc.info["paper"] and sc.checks, f"{name} names no paper or has no checks"
    checks = sc.evaluate(sc.run())
    failed = [str(c) for c in checks if not c.passed]
    assert not failed, failed
