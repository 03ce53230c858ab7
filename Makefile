# `make demo` and `make test` set everything up on a fresh machine: the virtual environment, the
# pinned dependencies (requirements.txt) and the project itself, then run.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Local wheel folder of this workplace (holds the CPU build of torch); harmless where absent.
FIND_LINKS := $(if $(wildcard /opt/wheels),--find-links /opt/wheels,)
DEMO_OUT ?= out/demo
PYTEST_ARGS ?=

.PHONY: setup demo test bench clean

setup: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# pip 23 cannot resolve cadquery's dependencies: upgrade it first.
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(FIND_LINKS) -r requirements.txt
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/wireframe100k build recipes/demo.yaml --out $(DEMO_OUT)
	$(BIN)/wireframe100k verify $(DEMO_OUT)
	$(BIN)/wireframe100k show $(DEMO_OUT) --out $(DEMO_OUT)/contact-sheet.png

test: $(STAMP)
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) out .pytest_cache
