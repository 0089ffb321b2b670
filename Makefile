# Two commands do everything on a fresh machine: `make demo` and `make test`.
VENV   ?= .venv
PYTHON ?= python3
PY      = $(VENV)/bin/python

.PHONY: all venv fmus demo test bench mutate clean

all: demo

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,sweep]"
	touch $@

venv: $(VENV)/.installed

fmus: venv
	$(PY) -m cosim build

demo: fmus
	$(PY) -m cosim demo --out out

# pytest exits 5 when it collects no test: that is a failure of this suite, said plainly
test: fmus
	$(PY) -m pytest -q; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests"; fi; exit $$rc

# the mutation probe (tests/mutation/mutants.toml): not part of `make test`, about a minute per mutant
mutate: venv
	$(PY) tests/mutation/probe.py --jobs 2

bench: fmus
	$(PY) benchmarks/bench_plants.py --no-build
	$(PY) benchmarks/bench_master.py
	$(PY) benchmarks/bench_fourbar.py

clean:
	rm -rf build out fmus/*.fmu fmus/fmi3 .pytest_cache
