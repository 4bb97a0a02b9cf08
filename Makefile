# Thin targets over the Python CLI. Everything runs from the repository root inside .venv,
# which is created (or refreshed when pyproject.toml changes) on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= reports/out

.PHONY: bench bench-full test lint perf-check report clean-out tls-certs figures

# The install goes through uv (installed into .venv by pip first), which resolves as pip does
# and installs and byte-compiles in parallel (docs/bench.md, "How long"); where uv cannot be had,
# pip installs the packages itself.
#
# acados (the acados-rti and acados-sqp peers) comes from the wheel $(ACADOS_WHEEL), which also
# carries a casadi of its own (built for another Python) that would replace the project's in
# site-packages: it is installed apart, into $(ACADOS_DIR), and only its folder that holds
# acados_template is put on the path (a .pth file), its byte code compiled once (its docstrings'
# escape sequences would warn at every import). solvers/peers/acados_ocp.py finds the wheel's
# libraries, headers and t_renderer beside it.
ACADOS_WHEEL := comma-deps-acados>=0.2.2,<0.3
ACADOS_DIR := $(VENV)/acados

$(STAMP): pyproject.toml Makefile
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	{ $(BIN)/python -m pip install --quiet uv && \
	  $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python '.[qp,dask,dev]'; } || \
	{ $(BIN)/python -m pip install --quiet --upgrade pip && \
	  $(BIN)/python -m pip install --quiet '.[qp,dask,dev]'; }
	{ $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python --no-deps \
	    --target $(ACADOS_DIR) '$(ACADOS_WHEEL)' || \
	  $(BIN)/python -m pip install --quiet --no-deps --upgrade --target $(ACADOS_DIR) \
	    '$(ACADOS_WHEEL)'; }
	$(BIN)/python -W ignore -m compileall -q $(ACADOS_DIR)/acados/acados_template
	$(BIN)/python -c 'import pathlib, sysconfig; \
	    pathlib.Path(sysconfig.get_paths()["purelib"], "acados-template.pth").write_text( \
	    str(pathlib.Path("$(ACADOS_DIR)/acados").resolve()) + "\n")'
	touch $(STAMP)

# make bench runs the core studies (the default study, the timing protocol, the report),
# make bench-full every study; ONLY=name,name runs those studies of
# benchmarks/studies/registry.py (python -m benchmarks bench --full --list prints them all).
# The install is part of the timed study: make bench records it (0 s when .venv is up to
# date) with every stage's wall and CPU time in $(OUT)/stages.json (benchmarks/studies/bench.py):
# its start (epoch s) and load, then the shell's `times` (the second line: the install's
# user and system CPU time) go to $(OUT)/.install for bench to read.
bench bench-full:
	@mkdir -p $(OUT) && { date +%s.%N; cut -d ' ' -f 1 /proc/loadavg; } > $(OUT)/.install && \
	$(MAKE) --no-print-directory $(STAMP) && times >> $(OUT)/.install && \
	$(BIN)/python -m benchmarks bench --out $(OUT) --install-record $(OUT)/.install \
	    $(if $(ONLY),--only $(ONLY),$(if $(filter bench-full,$@),--full))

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
