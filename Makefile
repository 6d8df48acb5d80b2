# Quick start: `make play` and `make test`. Both create .venv from nothing.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test

.PHONY: play test lint bench soak clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $@

$(TEST_STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@ $(STAMP)

play: $(STAMP)
	$(BIN)/python main.py

test: $(TEST_STAMP)
	$(BIN)/ruff check .
	$(BIN)/mypy
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy $(BIN)/python -m pytest

BENCHES := adaptation safety store tunnels mirror_square ring_wire emg emg_joint emg_trigger frame headless startup video study camera

bench: $(STAMP)
	@for b in $(BENCHES); do echo "== bench/$$b.py"; \
	  SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy $(BIN)/python bench/$$b.py || exit 1; done

# the reliability suite: fuzz, kills, stale/resume, and safety measured on the wire
# (100 robot stops per rate, quiet and loaded); minutes, not part of `make test`
soak: $(TEST_STAMP)
	SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy $(BIN)/python tests/soak/soak_suite.py

clean:
	rm -rf $(VENV) build *.egg-info
