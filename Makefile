# Thin targets over the Python CLI. Everything runs from the repository root inside .venv,
# which is created (or refreshed when pyproject.toml changes) on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= reports/out

.PHONY: bench test lint perf-check report clean-out tls-certs figures

# The install goes through uv (installed into .venv by pip first), which resolves as pip does
# and installs and byte-compiles in parallel (docs/bench.md, "How long"); where uv cannot be had,
# pip installs the packages itself.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	{ $(BIN)/python -m pip install --quiet uv && \
	  $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python '.[qp,dask,dev]'; } || \
	{ $(BIN)/python -m pip install --quiet --upgrade pip && \
	  $(BIN)/python -m pip install --quiet '.[qp,dask,dev]'; }
	touch $(STAMP)

# ONLY=name,name runs those studies of benchmarks/studies/registry.py (python -m benchmarks bench
# --list prints them). The install is part of the timed study: make bench records it (0 s when .venv is up to
# date) with every stage's wall and CPU time in $(OUT)/stages.json (benchmarks/studies/bench.py):
# its start (epoch s) and load, then the shell's `times` (the second line: the install's
# user and system CPU time) go to $(OUT)/.install for bench to read.
bench:
	@mkdir -p $(OUT) && { date +%s.%N; cut -d ' ' -f 1 /proc/loadavg; } > $(OUT)/.install && \
	$(MAKE) --no-print-directory $(STAMP) && times >> $(OUT)/.install && \
	$(BIN)/python -m benchmarks bench --out $(OUT) --install-record $(OUT)/.install \
	    $(if $(ONLY),--only $(ONLY))

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# The README's pictures (docs/figures/) from the report of $(OUT), after make bench
figures: $(STAMP)
	$(BIN)/python -m benchmarks report $(OUT) --figures-to docs/figures

perf-check: $(STAMP)
	$(BIN)/python -m benchmarks perf-check --out $(OUT)/perf

# A private CA and the certificates of a TLS Dask cluster (docs/cli.md: A Dask cluster) -> $(TLS)/
TLS ?= tls
tls-certs: $(STAMP)
	$(BIN)/python -m benchmarks tls-certs --out $(TLS)

clean-out:
	rm -rf $(OUT)
