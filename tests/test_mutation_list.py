"""The mutation probe's list stays applicable: every mutant's text occurs exactly once in its file
(a refactoring that moves it makes this fail, not the probe silently test nothing), and every test
file it names exists. The probe itself runs with `make mutate`, not here."""
import importlib.util
from pathlib import Path

HERE = Path(__file__).parent


def test_every_mutant_applies_once_and_names_existing_tests():
    spec = importlib.util.spec_from_file_location("probe", HERE / "mutation" / "probe.py")
    probe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(probe)
    mutants = probe.load_mutants()          # raises SystemExit naming the mutant whose text is not there once
    assert len(mutants) >= 9
    assert len({m["name"] for m in mutants}) == len(mutants)
    for m in mutants:
        assert m["old"] != m["new"], m["name"]
        missing = [t for t in m["tests"] if not (probe.ROOT / t.split("::")[0]).is_file()]   # a file or a test in it
        assert missing == [], f"{m['name']}: no such test file {missing}"
