# Each target sets up .venv and installs the project from pyproject.toml if needed, every
# dependency at the version pinned in requirements.lock (the tested, reproducible stack).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock

.PHONY: demo test bench notebooks docs app lock clean

$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# --no-compile: modules are byte-compiled when first imported, not all of every package at install
	# (33 s instead of 81 s here for the whole stack, measured 2026-12-17)
	$(BIN)/python -m pip install --quiet --no-compile -c $(LOCK) -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/workbench study run studies/fidelity.toml --out reports/fidelity

# Test files run in TEST_WORKERS processes (pytest-xdist), each file's tests in one of them, so a
# module's fixtures are built once: on 2 cores the suite took 11 min 15 s against 18 min 48 s in one
# process with numba's cache warm, and 13 min 58 s – 17 min 05 s on a fresh clone (2026-12-23); 11 min 40 s – 15 min 11 s
# once the kernel compiled once per use (2026-12-24). Tests that start processes of their own (a study's --jobs 2, Dask)
# share the cores.
TEST_WORKERS ?= 2
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

notebooks: $(STAMP)
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e ".[test,notebooks]"
	$(BIN)/jupyter lab $(if $(filter 0,$(shell id -u)),--allow-root) studies/notebooks

# The documentation site (Sphinx, MyST, myst-nb; notebooks executed), warnings as errors.
DOCS_STAMP := $(VENV)/.installed-docs
$(DOCS_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e ".[test,docs]"
	touch $(DOCS_STAMP)

# -E: a fresh environment each time (the tutorials are executed anew anyway, and a changed docstring or
# extension is always seen).
docs: $(DOCS_STAMP)
	$(BIN)/python -m sphinx -E -W --keep-going -n -b html docs docs/_build/html
	@echo "documentation: docs/_build/html/index.html"

# The tuning notebook (and the fidelity explorer) as pages without code cells, on localhost.
APP_PORT ?= 8866
APP_STAMP := $(VENV)/.installed-app
$(APP_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e ".[test,app]"
	touch $(APP_STAMP)

app: $(APP_STAMP)
	@echo "the tuning app: http://127.0.0.1:$(APP_PORT)/voila/render/tune_soft_speed.ipynb (Ctrl-C stops it)"
	$(BIN)/voila --no-browser --port=$(APP_PORT) --Voila.ip=127.0.0.1 studies/notebooks

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

# Re-resolve the newest versions pyproject.toml allows into requirements.lock (then run make test).
lock:
	rm -rf .lock-venv
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet -e ".[test,docs,app]"
	{ echo "# Pinned by 'make lock' from pyproject.toml ($$(.lock-venv/bin/python --version)); make installs with -c."; \
	  .lock-venv/bin/python -m pip freeze --exclude-editable; } > $(LOCK)
	rm -rf .lock-venv

clean:
	rm -rf $(VENV) reports docs/_build
