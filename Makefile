# Two commands do all set-up on a fresh machine:
#   make serve   install (first time) and start the service on the bundled default model
#   make test    install (first time, with test tools) and run the test suite
# Every install goes through requirements.lock (pip constraints); `make lock` refreshes it.
VENV := .venv
BIN := $(VENV)/bin
PORT ?= 8000
LOCK := requirements.lock
PIP := $(BIN)/pip install -q -c $(LOCK)

$(BIN)/activate:
	python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.runtime: $(BIN)/activate pyproject.toml $(LOCK)
	$(PIP) torch   # the lock pins the CPU wheel; any other version pulls a CUDA build
	$(PIP) -e .
	touch $@

$(VENV)/.dev: $(VENV)/.runtime $(LOCK)
	$(PIP) -e ".[train,test]"
	bash scripts/install_test_tools.sh
	touch $@

.PHONY: serve test lock
serve: $(VENV)/.runtime
	$(BIN)/imos serve --host 0.0.0.0 --port $(PORT)

test: $(VENV)/.dev
	$(BIN)/python -m pytest -q

# Re-resolve every dependency from pyproject.toml's ranges in a throw-away venv and pin the result.
lock:
	rm -rf .lockenv && python3 -m venv .lockenv && .lockenv/bin/pip install -q --upgrade pip
	.lockenv/bin/pip install -q torch==2.13.0 && .lockenv/bin/pip install -q -e ".[train,test,ray]"
	{ sed -n '1,3p' $(LOCK); .lockenv/bin/pip freeze --exclude-editable | grep -v '^-e'; } > $(LOCK).new
	mv $(LOCK).new $(LOCK) && rm -rf .lockenv
