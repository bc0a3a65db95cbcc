# Every target does its own set-up: `make test` and `make book` on a fresh machine just work.
SHELL := /bin/bash
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SCALE ?= standard

.PHONY: test book bench data llvm clean clean-book lint

$(STAMP): pyproject.toml
	@command -v $(PY) >/dev/null || { echo "error: $(PY) not found; set PY=python3.x (>= 3.10)"; exit 1; }
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch first and pinned: this takes the CPU build; a bare requirement would pull CUDA (GBs)
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e '.[baselines,render,book,test]'
	$(BIN)/python -m ipykernel install --sys-prefix --name python3 >/dev/null
	@bash scripts/ensure-llvm.sh || true
	touch $(STAMP)

llvm:
	bash scripts/ensure-llvm.sh

test: $(STAMP)
	$(BIN)/python -m pytest -q

book: $(STAMP)
	GENSSS_SCALE=$(SCALE) $(BIN)/python book/build.py

data: $(STAMP)
	$(BIN)/python -m gensss.synth build all --scale $(SCALE)

bench: $(STAMP)
	for b in bench/*.py; do $(BIN)/python $$b || exit 1; done

lint: $(STAMP)
	$(BIN)/python -m ruff check gensss tests bench book/build.py

clean-book:
	rm -rf _book book/.cache

clean: clean-book
	rm -rf $(VENV)
