# Two commands do all set-up on a fresh machine:
#   make serve   install (first time) and start the service on the bundled default model
#   make test    install (first time, with test tools) and run the test suite
VENV := .venv
BIN := $(VENV)/bin
PORT ?= 8000

$(BIN)/activate:
	python3 -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.runtime: $(BIN)/activate pyproject.toml
	$(BIN)/pip install -q torch==2.13.0   # the CPU wheel; any other version pulls a CUDA build
	$(BIN)/pip install -q -e .
	touch $@

$(VENV)/.dev: $(VENV)/.runtime
	$(BIN)/pip install -q -e ".[train,test]"
	bash scripts/install_test_tools.sh
	touch $@

.PHONY: serve test
serve: $(VENV)/.runtime
	$(BIN)/imos serve --host 0.0.0.0 --port $(PORT)

test: $(VENV)/.dev
	$(BIN)/python -m pytest -q
