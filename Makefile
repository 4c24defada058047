# Two commands do all set-up on a fresh machine:
#   make serve   install (first time) and start the service on the bundled default model
#   make test    install (first time, with test tools) and run the test suite
# Every install goes through requirements.lock (pip constraints); `make lock` refreshes it.
VENV := .venv
BIN := $(VENV)/bin
PORT ?= 8000
LOCK := requirements.lock
PIP := $(BIN)/pip install -q -c $(LOCK)
# FBX export runs Blender (bpy) in its own venv: bpy 5.0.1 needs numpy < 2 (service/export/fbx.py).
BLENDER_VENV := .venv-blender
BLENDER_LOCK := requirements-blender.lock

$(BIN)/activate:
	python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.runtime: $(BIN)/activate pyproject.toml $(LOCK)
	$(PIP) torch   # the lock pins the CPU wheel; any other version pulls a CUDA build
	$(PIP) -e .
	touch $@

$(VENV)/.dev: $(VENV)/.runtime $(LOCK) $(BLENDER_VENV)/.installed
	$(PIP) -e ".[train,test]"
	bash scripts/install_test_tools.sh
	touch $@

$(BLENDER_VENV)/.installed: $(BLENDER_LOCK)
	python3 -m venv $(BLENDER_VENV)
	$(BLENDER_VENV)/bin/pip install -q --upgrade pip
	$(BLENDER_VENV)/bin/pip install -q -r $(BLENDER_LOCK)
	touch $@

.PHONY: serve test lock blender
blender: $(BLENDER_VENV)/.installed  # FBX export (format=fbx); without it the API answers 501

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
