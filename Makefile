# Every target does its own set-up: `make test` and `make book` on a fresh machine just work.
SHELL := /bin/bash
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SCALE ?= standard
# What a chapter's kernel sees, in `make book` and `make lab` alike: the scale, this
# checkout's package first, the inline plots. (Both run the kernel spec `python3` installed
# below, in the notebook's own folder book/.)
KERNEL_ENV := GENSSS_SCALE=$(SCALE) PYTHONPATH=$(CURDIR)$${PYTHONPATH:+:$$PYTHONPATH} \
	MPLBACKEND=module://matplotlib_inline.backend_inline

.PHONY: test book check-book lab bench data llvm clean clean-book lint strip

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

# TEST_JOBS: pytest-xdist workers (default one per core); whole files go to one worker, and
# the workers share the smoke result cache (tests/conftest.py), so nothing is computed twice
TEST_JOBS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadfile --no-loadscope-reorder --durations=15

# JOBS=N: chapters executed at once (default one per core, at most 4; JOBS=1 one by one)
book: $(STAMP)
	$(KERNEL_ENV) $(BIN)/python book/build.py $(if $(JOBS),--jobs $(JOBS))

# Every page of _book/ in headless Chromium (Debian's package; installed here when root).
check-book: $(STAMP)
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && \
		{ apt-get update -qq && apt-get install -y -qq chromium >/dev/null; }; } || \
		{ echo "error: no chromium; as root: apt-get install -y chromium"; exit 1; }
	@test -f _book/index.html || { echo "error: no _book/index.html: run make book first"; exit 1; }
	$(BIN)/python book/check.py _book

# The chapters in JupyterLab (its own extra, so `make test` stays lean). A chapter run
# there gives the build's figures: same kernel, working directory book/, scale and backend.
$(VENV)/.lab-installed: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[lab]'
	touch $@

lab: $(VENV)/.lab-installed
	$(KERNEL_ENV) $(BIN)/jupyter lab --ServerApp.root_dir=book \
		$$([ "$$(id -u)" = 0 ] && echo --allow-root)

data: $(STAMP)
	$(BIN)/python -m gensss.synth build all --scale $(SCALE)

bench: $(STAMP)
	for b in bench/*.py; do $(BIN)/python $$b || exit 1; done

# Notebooks are stored without outputs (nbstripout; cell ids kept): `make strip` strips
# them, `make lint` fails while one holds outputs or run metadata.
STRIP := $(BIN)/nbstripout --keep-id --extra-keys "cell.metadata.execution cell.metadata.ExecuteTime"

lint: $(STAMP)
	$(BIN)/python -m ruff check gensss tests bench book/build.py book/check.py
	$(STRIP) --verify book/*.ipynb || { echo "notebooks hold outputs: make strip"; exit 1; }

strip: $(STAMP)
	$(STRIP) book/*.ipynb

clean-book:
	rm -rf _book book/.cache

clean: clean-book
	rm -rf $(VENV)
