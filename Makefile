# Two commands set everything up: `make demo` and `make test`.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
# CI runs the slow tests too, at this fraction of their full size.
SLOW_SCALE ?= 0.25

.PHONY: venv demo test test-full bench lint format wheel check-wheel lock check-ranges clean repro-2d

$(STAMP): requirements.lock pyproject.toml setup.py
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -r requirements.lock
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/cbnirl fit --world semicircle --out runs/demo --force

test: $(STAMP)
	$(BIN)/pytest -q
	CBNIRL_SLOW_SCALE=$(SLOW_SCALE) $(BIN)/pytest -q --run-slow -m slow

test-full: $(STAMP)
	CBNIRL_SLOW_SCALE=1 $(BIN)/pytest -q --run-slow

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_qstar.py
	$(BIN)/python benchmarks/bench_gibbs.py
	$(BIN)/python benchmarks/bench_predict.py
	$(BIN)/python benchmarks/bench_arm.py

# The paper's 2D figures (Fig. 3, Fig. 4 left and right), resumable; EXECUTOR=ray for Ray.
EXECUTOR ?= local
repro-2d: $(STAMP)
	$(BIN)/python paper_repro/fig3.py --executor $(EXECUTOR)
	$(BIN)/python paper_repro/fig4_left.py --executor $(EXECUTOR)
	$(BIN)/python paper_repro/fig4_right.py --executor $(EXECUTOR)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

wheel: $(STAMP)
	rm -rf dist
	$(BIN)/python -m pip wheel -q --no-deps --no-build-isolation -w dist .

check-wheel: wheel
	$(BIN)/python .ci/check_wheel.py dist/cbnirl-*.whl

# Re-resolve the pins from pyproject's ranges and the test and ray extras (torch first, so pip
# keeps the CPU build).
lock:
	rm -rf .venv-lock
	$(PY) -m venv .venv-lock
	.venv-lock/bin/python -m pip install -q --upgrade pip setuptools wheel
	.venv-lock/bin/python -m pip install -q torch==2.13.0
	.venv-lock/bin/python -m pip install -q ".[test,ray]"
	( head -2 requirements.lock; .venv-lock/bin/python -m pip freeze --all --exclude-editable \
	  | grep -v -E '^(pip|cbnirl)[= ]' ) > requirements.lock.new
	mv requirements.lock.new requirements.lock
	rm -rf .venv-lock

# Install from pyproject's ranges instead of the lock (what `pip install cbnirl` resolves to today),
# in a fresh venv, and run the fast tests and one default fit there; lists the versions that differ
# from the lock. The venv is kept only if a step fails.
RANGES := .venv-ranges
check-ranges:
	rm -rf $(RANGES)
	$(PY) -m venv $(RANGES)
	$(RANGES)/bin/python -m pip install -q --upgrade pip setuptools wheel
	$(RANGES)/bin/python -m pip install -q torch==2.13.0
	$(RANGES)/bin/python -m pip install -q -e ".[test,ray]"
	$(RANGES)/bin/python -m pip freeze --all --exclude-editable > $(RANGES)/freeze.txt
	$(RANGES)/bin/python .ci/compare_pins.py requirements.lock $(RANGES)/freeze.txt
	$(RANGES)/bin/cbnirl --version
	$(RANGES)/bin/pytest -q -x -p no:cacheprovider -m "not slow"
	tmp=$$(mktemp -d) && $(RANGES)/bin/cbnirl fit --world semicircle --out $$tmp/run --no-progress \
	  && test -s $$tmp/run/posterior.nc && rm -rf $$tmp
	rm -rf $(RANGES)
	@echo "check-ranges: pyproject's ranges install and pass"

clean:
	rm -rf build dist *.egg-info .pytest_cache .ruff_cache
