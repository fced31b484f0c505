# The README's two commands: `make run` (the main job) and `make test` (the suite).
# Each creates .venv if missing and installs the pinned requirements into it.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run demo test lint bench install clean

$(STAMP): requirements.txt requirements-dev.txt setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

install: $(STAMP)

# The main job: DDPG + PER + GER trained through the ROS 2 node graph (1 learner, 2 sim/actor pairs),
# about 10 minutes here, then plots and a noise-free evaluation of the final policy.
RUN_EPISODES ?= 600
RUN_STAMP := $(shell date +%Y%m%d-%H%M%S)
RUN_DIR ?= runs/make_run-$(RUN_STAMP)
run: $(STAMP)
	$(VENV)/bin/kuka_rl launch config/ddpg_per_ger.yaml --actors 2 --episodes $(RUN_EPISODES) --out $(RUN_DIR)
	$(VENV)/bin/kuka_rl plot $(RUN_DIR) --out $(RUN_DIR)/plots
	$(VENV)/bin/kuka_rl evaluate --checkpoint $(RUN_DIR)/checkpoint --split default --episodes 20
	@echo "run directory: $(RUN_DIR) (progress.csv, summary.json, checkpoint/, plots/, tb/)"

demo: $(STAMP)
	$(VENV)/bin/kuka_rl demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) bench/env_throughput.py

clean:
	rm -rf $(VENV) build *.egg-info
