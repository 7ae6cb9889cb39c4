# Each target sets up .venv and installs the project from pyproject.toml if needed, every
# dependency at the version pinned in requirements.lock (the tested, reproducible stack).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock

.PHONY: demo test bench notebooks lock clean

$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/workbench study run studies/fidelity.toml --out reports/fidelity

test: $(STAMP)
	$(BIN)/python -m pytest -q

notebooks: $(STAMP)
	$(BIN)/python -m pip install --quiet -c $(LOCK) -e ".[test,notebooks]"
	$(BIN)/jupyter lab $(if $(filter 0,$(shell id -u)),--allow-root) studies/notebooks

bench: $(STAMP)
	$(BIN)/python bench/run_all.py

# Re-resolve the newest versions pyproject.toml allows into requirements.lock (then run make test).
lock:
	rm -rf .lock-venv
	$(PYTHON) -m venv .lock-venv
	.lock-venv/bin/python -m pip install --quiet --upgrade pip
	.lock-venv/bin/python -m pip install --quiet -e ".[test]"
	{ echo "# Pinned by 'make lock' from pyproject.toml ($$(.lock-venv/bin/python --version)); make installs with -c."; \
	  .lock-venv/bin/python -m pip freeze --exclude-editable; } > $(LOCK)
	rm -rf .lock-venv

clean:
	rm -rf $(VENV) reports
