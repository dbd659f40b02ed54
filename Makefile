# cj_envs: the two commands of the README are `make demo` and `make test`.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.cj_envs-installed

.PHONY: setup demo test test-slow lint bench clean

# torch first, pinned: it is the CPU wheel on these machines; an unpinned torch would pull a
# multi-GB CUDA build. `.[all]` then finds its torch requirement satisfied.
# A venv whose cj_envs is installed (editable) from another checkout is refused, not re-pointed
# here: `make demo VENV=../main/.venv` from a clone would otherwise move that checkout's install.
$(STAMP): pyproject.toml
	@if [ -x $(BIN)/python ]; then \
	  from=$$(cd / && $(abspath $(BIN))/python -c "import pathlib, cj_envs; print(pathlib.Path(cj_envs.__file__).resolve().parents[1])" 2>/dev/null); \
	  if [ -n "$$from" ] && [ "$$from" != "$(CURDIR)" ]; then \
	    echo "make: $(VENV) has cj_envs installed from $$from, not from $(CURDIR); use a venv of this checkout (VENV=.venv)" >&2; exit 1; \
	  fi; \
	fi
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install torch==2.13.0
	$(BIN)/pip install -e ".[all]"
	touch $(STAMP)

setup: $(STAMP)

demo: setup
	MPLBACKEND=Agg $(BIN)/cj-envs demo

test: setup
	MPLBACKEND=Agg MUJOCO_GL=egl $(BIN)/python -m pytest -q -n 2

test-slow: setup
	MPLBACKEND=Agg MUJOCO_GL=egl $(BIN)/python -m pytest -q -m slow

lint: setup
	$(BIN)/ruff check cj_envs agents tests scripts

bench: setup
	MPLBACKEND=Agg $(BIN)/python scripts/bench_wrist.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
