"""The mutation probe: does the suite catch the bugs of tests/mutation/mutants.toml?

Each mutant (a file, a text that occurs in it exactly once, its replacement, the tests that should
catch it) is applied alone to a scratch copy of the last commit; the FMUs are rebuilt there
(`cosim build`, into the copy's fmus/), the mutant's tests run (pytest, stopping at the first
failure), the copy restored. A mutant is caught when its tests fail; one that breaks the build is
caught by the build. Prints one line per mutant and the survivors; exit status 1 if any survived,
2 if the list is bad or a mutant could not be judged (its tests not found or not collected; this
wins over 1), 130 if interrupted. Each copy must build unmutated first. Not part of `make test`:
`make mutate`, about a minute per mutant.

    .venv/bin/python tests/mutation/probe.py                 # every mutant
    .venv/bin/python tests/mutation/probe.py --only curvature  # those whose name contains it
    .venv/bin/python tests/mutation/probe.py --mutants my.toml # another list, same format
    .venv/bin/python tests/mutation/probe.py --jobs 2          # two at a time, each in its own copy
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
MUTANTS = Path(__file__).with_name("mutants.toml")


def load_mutants(path: Path = MUTANTS) -> list[dict]:
    """The mutants, each checked: its file exists and its text occurs in it exactly once."""
    try:
        mutants = tomllib.loads(path.read_text())["mutant"]
    except (OSError, tomllib.TOMLDecodeError, KeyError) as err:
        raise SystemExit(f"probe: {path}: not a list of [[mutant]] tables ({err})")
    for i, m in enumerate(mutants):
        where = f"{path.name}: mutant[{i}]"
        missing = [k for k in ("name", "file", "old", "new", "tests") if k not in m]
        if missing:
            raise SystemExit(f"probe: {where} lacks {', '.join(missing)}")
        if not (isinstance(m["tests"], list) and m["tests"] and all(isinstance(t, str) for t in m["tests"])):
            raise SystemExit(f"probe: {where} ({m['name']}): tests = {m['tests']!r} must be a non-empty list of test paths")
        if m["old"] == m["new"]:
            raise SystemExit(f"probe: {where} ({m['name']}): new is the same text as old")
        target = ROOT / m["file"]
        count = target.read_text().count(m["old"]) if target.is_file() else -1
        if count != 1:
            raise SystemExit(f"probe: {where} ({m['name']}): its text occurs {max(count, 0)} times in {m['file']}, "
                             f"not once" + (" (no such file)" if count < 0 else ""))
    return mutants


def scratch_copy() -> Path:
    """The last commit's files (``git archive HEAD``), in a temporary folder: what is committed is
    what is probed, whatever the working tree holds meanwhile (the build's output and caches are
    not in it)."""
    copy = Path(tempfile.mkdtemp(prefix="cosim-mutate-"))
    archive = subprocess.run(["git", "archive", "--format=tar", "HEAD"], cwd=ROOT, capture_output=True, check=True)
    subprocess.run(["tar", "-x", "-C", str(copy)], input=archive.stdout, capture_output=True, check=True)
    return copy


TIMEOUT = 1800   # s for one build or one mutant's tests: a mutant that makes a plant loop is not judged


class ProbeError(Exception):
    """A mutant that could not be judged: its text not once in the copy, its tests not found, not
    collected or not imported, a build or test run past TIMEOUT."""


def build(copy: Path, env: dict) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "cosim", "build"], cwd=copy, env=env, capture_output=True, text=True,
                          timeout=TIMEOUT)


def run(mutant: dict, copy: Path) -> tuple[bool, str]:
    """(caught, what caught it or why not) for one mutant applied to the copy, then undone."""
    target = copy / mutant["file"]
    original = target.read_text()
    if original.count(mutant["old"]) != 1:      # the last commit differs from the working tree there
        raise ProbeError(f"its text occurs {original.count(mutant['old'])} times in the last commit's {mutant['file']}")
    target.write_text(original.replace(mutant["old"], mutant["new"]))
    env = {**os.environ, "PYTHONPATH": str(copy)}
    try:
        if build(copy, env).returncode:        # the copy built unmutated (worker): the mutant broke it
            return True, "the build fails"
        tests = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *mutant["tests"]],
                               cwd=copy, env=env, capture_output=True, text=True, timeout=TIMEOUT)
        failed = [line.split(" - ")[0] for line in tests.stdout.splitlines() if line.startswith(("FAILED", "ERROR"))]
        if tests.returncode == 0:
            return False, f"{len(mutant['tests'])} test files pass"
        if tests.returncode != 1:     # 2: not collected or imported, 4: a bad test path, 5: no test: not a catch
            raise ProbeError(f"pytest exited {tests.returncode} on {' '.join(mutant['tests'])}: "
                             + ((tests.stdout + tests.stderr).strip().splitlines() or ["no output"])[-1])
        return True, failed[0] if failed else (tests.stdout.strip().splitlines() or ["pytest failed"])[-1]
    finally:
        target.write_text(original)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="apply each mutant of tests/mutation/mutants.toml alone and run its tests")
    ap.add_argument("--only", default="", help="only the mutants whose name contains this text")
    ap.add_argument("--mutants", type=Path, default=MUTANTS, help=f"the list of mutants (default: {MUTANTS.name})")
    ap.add_argument("--jobs", type=int, default=1, help="mutants run at once, each in its own scratch copy (default 1)")
    args = ap.parse_args(argv)
    try:
        mutants = [m for m in load_mutants(args.mutants) if args.only in m["name"]]
    except SystemExit as err:          # a bad list is an input error: its sentence and status 2
        print(err, file=sys.stderr)
        return 2
    if not mutants:
        print(f"probe: no mutant's name contains {args.only!r}", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print(f"probe: --jobs {args.jobs}: must be a number of mutants at once, 1 or more", file=sys.stderr)
        return 2
    survivors, errors, lock, stopping = [], [], threading.Lock(), threading.Event()
    copies = []        # every scratch copy made, removed at the end whatever happened

    def worker(queue: list[dict]) -> None:
        """Takes mutants from the shared queue and runs each in this worker's own scratch copy; a
        mutant that cannot be judged is an error, never a catch."""
        copy = None
        try:
            copy = scratch_copy()
            with lock:
                copies.append(copy)
            built = build(copy, {**os.environ, "PYTHONPATH": str(copy)})
            if built.returncode:
                raise subprocess.SubprocessError("the last commit does not build: "
                                                 + ((built.stdout + built.stderr).strip().splitlines() or ["?"])[-1])
            while True:
                with lock:
                    if not queue or stopping.is_set():
                        return
                    m = queue.pop(0)
                t0 = time.perf_counter()
                try:
                    caught, why = run(m, copy)
                    verdict = "caught  " if caught else "SURVIVED"
                except (ProbeError, OSError, subprocess.SubprocessError) as err:
                    caught, why, verdict = None, str(err), "ERROR   "
                with lock:
                    if stopping.is_set():        # interrupted: the children were too, no verdict
                        return
                    print(f"{verdict} [{time.perf_counter() - t0:4.0f} s] {m['name']}: {why}", flush=True)
                    (errors if caught is None else survivors if not caught else []).append(m["name"])
        except (OSError, subprocess.SubprocessError) as err:
            with lock:
                print(f"probe: a scratch copy of the last commit could not be made or built: {err}", file=sys.stderr)
                errors.extend(m["name"] for m in queue)
                queue.clear()
        finally:
            if copy is not None:
                shutil.rmtree(copy, ignore_errors=True)

    queue = list(mutants)
    threads = [threading.Thread(target=worker, args=(queue,)) for _ in range(max(1, min(args.jobs, len(mutants))))]
    for th in threads:
        th.start()
    try:
        for th in threads:
            th.join()
    except KeyboardInterrupt:       # the workers end after their current mutant (its children were interrupted too)
        stopping.set()
        with lock:
            queue.clear()
        for th in threads:
            th.join()
        print("probe: interrupted; no summary", file=sys.stderr)
        return 130
    finally:
        for copy in copies:
            shutil.rmtree(copy, ignore_errors=True)
    print(f"{len(mutants) - len(survivors) - len(errors)} of {len(mutants)} mutants caught" +
          (f"; survivors: {'; '.join(survivors)}" if survivors else "") +
          (f"; not judged: {'; '.join(errors)}" if errors else ""))
    return 2 if errors else 1 if survivors else 0


if __name__ == "__main__":
    sys.exit(main())
