# Thin targets over the Python CLI. Everything runs from the repository root inside .venv,
# which is created (or refreshed when pyproject.toml changes) on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= reports/out

.PHONY: bench test lint perf-check report clean-out

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet '.[qp,dask,dev]'
	touch $(STAMP)

bench: $(STAMP)
	$(BIN)/python -m benchmarks suite --config benchmarks/configs/default.toml --out $(OUT)
	$(BIN)/python -m benchmarks suite --config benchmarks/configs/scenarios.toml --out $(OUT)
	$(BIN)/python -m benchmarks suite --config benchmarks/configs/realtime.toml --out $(OUT)
	$(BIN)/python -m benchmarks suite --config benchmarks/configs/robustness.toml --out $(OUT)
	$(BIN)/python -m benchmarks limit --out $(OUT)
	$(BIN)/python -m benchmarks horizon --out $(OUT)
	$(BIN)/python -m benchmarks pareto --solvers ipopt,pmp,sqp --scenario paper --out $(OUT)/pareto/paper
	$(BIN)/python -m benchmarks pareto --solvers ipopt,pmp,sqp --scenario paper-ff --out $(OUT)/pareto/paper-ff
	$(BIN)/python -m benchmarks suite --config benchmarks/configs/speed.toml --workers 1 --out $(OUT)/speed
	$(BIN)/python -m benchmarks export --solver pmp-rt --measure --out $(OUT)/export
	$(BIN)/python -m benchmarks conformance --solver registered --out $(OUT) --no-fail
	$(BIN)/python -m benchmarks precision --solvers registered --out $(OUT)
	$(BIN)/python -m benchmarks report $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

perf-check: $(STAMP)
	$(BIN)/python -m benchmarks perf-check --out $(OUT)/perf

clean-out:
	rm -rf $(OUT)
