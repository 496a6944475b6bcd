# eyesim: every target installs what it needs first (the .venv stamp).
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
RUN     ?=
ARGS    ?=
SWEEP   ?= reward=full,no_force,no_overshoot,no_energy seed=0,1,2

.PHONY: setup train test test-all lint bench sweep tune fit report replay optimal clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test,bench]"
	touch $(STAMP)

setup: $(STAMP)

train: $(STAMP)
	$(BIN)/python -m agents.train $(ARGS)

# the default suite leaves out the learning runs marked slow (pyproject addopts); test-all
# runs every test (docs/testing.md)
test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=10 $(ARGS)

test-all: $(STAMP)
	$(BIN)/python -m pytest -q --durations=10 -m "slow or not slow" $(ARGS)

lint: $(STAMP)
	$(BIN)/ruff check eyesim agents tests bench hydra_plugins

bench: $(STAMP)
	$(BIN)/python -m bench.rollout
	$(BIN)/python -m bench.sac
	$(BIN)/python -m bench.train_speed
	$(BIN)/python -m bench.update_floor
	$(BIN)/python -m bench.recording
	$(BIN)/python -m bench.optimal
	$(BIN)/python -m bench.smoothed_search
	$(BIN)/python -m bench.learning_curve
	$(BIN)/python -m bench.learning

sweep: $(STAMP)
	$(BIN)/python -m agents.train --multirun $(SWEEP) $(ARGS)

tune: $(STAMP)
	$(BIN)/python -m agents.tune --multirun $(ARGS)

fit: $(STAMP)
	$(BIN)/python -m agents.fit --multirun $(ARGS)

report: $(STAMP)
	@test -n "$(RUN)" || (echo "usage: make report RUN=path/to/run_dir" && exit 2)
	$(BIN)/python -m agents.evaluate run_dir=$(RUN)

replay: $(STAMP)
	@test -n "$(RUN)" || (echo "usage: make replay RUN=path/to/run_dir" && exit 2)
	$(BIN)/rerun $(RUN)/saccades.rrd

optimal: $(STAMP)
	@test -n "$(RUN)" || (echo "usage: make optimal RUN=path/to/run_dir" && exit 2)
	$(BIN)/python -m agents.optimal run_dir=$(RUN) $(ARGS)

clean:
	rm -rf $(VENV) outputs multirun .pytest_cache
