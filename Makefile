# The README's two commands: `make run` (the main job) and `make test` (the suite).
# Each creates .venv if missing and installs the pinned requirements into it.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run demo test lint bench install clean results figures video recipe ablations ablation-figures study study-figures

$(STAMP): requirements.txt requirements-dev.txt setup.py setup.cfg package.xml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -r requirements-dev.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	@touch $(STAMP)

install: $(STAMP)

# The main job: the recipe (config/recipe.yaml: TD3 with a scripted burn-in, fast physics while training)
# trained through the ROS 2 node graph (1 learner, 2 sim/actor pairs) for 1,000 of the recipe's 1,500 episodes (to
# fit 25 minutes on 2 cores: docs/results.md, "Through the node graph"), then the
# best policy snapshot picked on validation scenes (all 10 on 100 scenes, the best 3 on 200 more; `select --during`
# runs the training and scores each snapshot as it appears, on the CPU time the graph leaves idle), plots, and a
# noise-free exact-physics evaluation on 100 scenes.
RUN_EPISODES ?= 1000
RUN_STAMP := $(shell date +%Y%m%d-%H%M%S)
RUN_DIR ?= runs/make_run-$(RUN_STAMP)
run: $(STAMP)
	$(VENV)/bin/kuka_rl select $(RUN_DIR) --episodes 100 --finalists 3 --final-episodes 200 --workers 2 \
		--during "$(VENV)/bin/kuka_rl launch config/recipe.yaml --actors 2 --episodes $(RUN_EPISODES) --out $(RUN_DIR)"
	$(VENV)/bin/kuka_rl plot $(RUN_DIR) --out $(RUN_DIR)/plots
	$(VENV)/bin/kuka_rl evaluate --checkpoint $(RUN_DIR)/selected_policy.json --split default --episodes 100 \
		--workers 2 --json $(RUN_DIR)/eval_default.json
	@echo "run directory: $(RUN_DIR) (progress.csv, summary.json, checkpoint/, snapshots/, selected_policy.json, plots/)"

# The recipe's three seeds (docs/results.md "The recipe"): about 20 minutes per run, two at a time. Resumable.
recipe: $(STAMP)
	$(VENV)/bin/kuka_rl experiment config/experiments/recipe.yaml

# The report's study at 10,000 episodes (docs/results.md): the six methods x 3 seeds, then the beyond-report set x 2
# seeds, trained in the fast physics, about 35-50 minutes per run on one core (30 runs). Resumable: rerun after an
# interruption; finished runs are archived as they end into docs/results/curves/ (commit them), and a run found
# there is not retrained. DDPG + PER + GER burns in from the formerly shipped DDPG + PER + GER policy (report §4.4).
STUDY_BURN_IN := runs/study/shipped_ddpg_burn_in_10k.safetensors
$(STUDY_BURN_IN): | $(STAMP)
	$(KUKA) burn-in --checkpoint kuka_rl/assets/report_ddpg_per_ger_policy.json --transitions 10000 --physics fast \
		--seed 0 --out $@
study: $(STAMP) $(STUDY_BURN_IN)
	$(KUKA) experiment config/experiments/report10k.yaml
	$(KUKA) experiment config/experiments/beyond10k.yaml
	$(PY) bench/report_claims.py
	$(MAKE) study-figures

# The report's figures redrawn at 10,000 episodes from the committed archives (docs/results/curves/report10k/ and
# beyond10k/), seed mean with the min-max band; a figure is drawn from the methods whose runs have finished so far.
CURVES := docs/results/curves
FIGURES := docs/figures
R10K := $(CURVES)/report10k
B10K := $(CURVES)/beyond10k
runs10k = $(strip $(foreach m,$(1),$(wildcard $(R10K)/$(m)/seed*/) $(wildcard $(B10K)/$(m)/seed*/)))
study-figures: $(STAMP)
	$(call report_figures,runs10k,study10k_)
	$(call plot_runs,runs10k,ddqn ddqn_per ddpg ddpg_per ddpg_her ddpg_per_ger,success,study10k_all_)

# The recipe's ablation (docs/results.md "Ablation"): each ingredient removed in turn, 3 seeds each (13-17 minutes
# per run with its selection and evaluations beside one other run on the 2-core VM of 2026-12-24, about 35 on its slower
# predecessor; 2-3 times that on a busy machine), then its curves against episodes and wall-clock from the committed archives
# (docs/results/curves/). Resumable; finished runs are archived as they end (commit docs/results/curves/).
ABLATIONS := no_footprint with_yaw no_burn_in one_step no_layer_norm utd1
ablations: $(STAMP)
	$(VENV)/bin/kuka_rl experiment config/experiments/recipe.yaml
	for a in $(ABLATIONS); do $(VENV)/bin/kuka_rl experiment config/experiments/ablation_$$a.yaml || exit 1; done
	$(MAKE) ablation-figures

# The recipe's runs are named recipe_mix and its ablation's ablation_mix_* (the names without "mix" are of the
# ten-object recipe, config/experiments/ten_objects/, drawn here as the "without the mix" curve).
ablation-figures: $(STAMP)
	$(VENV)/bin/kuka_rl plot $(wildcard $(CURVES)/recipe_mix/recipe/seed*/) $(wildcard $(CURVES)/recipe/recipe/seed*/) \
		$(foreach a,$(ABLATIONS),$(wildcard $(CURVES)/ablation_mix_$(a)/recipe/seed*/)) \
		--group --figures success --prefix ablation_ --out $(FIGURES)

# The results study (docs/results.md): 36 training runs + evaluations (about 90 minutes on 2 cores), 3-D GER
# with a scripted burn-in (about 15 minutes), the shipped policy (the silhouette recipe, 2 seeds x 10,000 episodes: about 1.5 hours), the figures in docs/figures/
# and kuka_rl/assets/shipped_policy.*. Resumable: rerun after an interruption and finished runs are skipped.
KUKA := $(VENV)/bin/kuka_rl
STUDY := runs/experiments/results
SHIPPED := runs/experiments/shipped_10k
GER3D := runs/experiments/ger3d_demo
GER3D_BURN_IN := runs/shipped/scripted_burn_in_3d.safetensors
$(GER3D_BURN_IN): | $(STAMP)
	$(KUKA) burn-in --scripted --config config/ddpg_per_ger_3d.yaml --transitions 4000 --out $@

results: $(STAMP) $(GER3D_BURN_IN)
	$(KUKA) experiment config/experiments/results.yaml --out $(STUDY)
	$(KUKA) experiment config/experiments/ger3d_demo.yaml --out $(GER3D)
	$(KUKA) experiment config/experiments/shipped_10k.yaml --out $(SHIPPED)
	$(KUKA) export $(foreach s,0 1,--checkpoint $(SHIPPED)/recipe/seed$(s)) --select-by default \
		--out kuka_rl/assets/shipped_policy --note "config/experiments/shipped_10k.yaml via make results"
	$(MAKE) figures
	$(MAKE) video
	$(KUKA) evaluate --checkpoint shipped --split test --episodes 200

# The report's figures from the run folders of one study: $(1) names a function from methods to their run
# folders, $(2) prefixes the file names. A figure is drawn from the methods that have finished runs (with a
# 5th argument, only once one of those methods has: the beyond-report figure needs more than its reference).
BEYOND := td3 sac ddpg_per_ger_scratch ddpg_per_ger_potential ddpg_per_ger_yaw ddpg_per_ger_3d
plot_runs = $(if $(call $(1),$(or $(5),$(2))),$(KUKA) plot $(call $(1),$(2)) --group --figures $(3) --prefix $(4) \
	--out $(FIGURES),@echo "figures: no finished run of $(or $(5),$(2)) yet")
define report_figures
	$(call plot_runs,$(1),ddqn ddqn_per,curves,$(2)fig1_ddqn_)
	$(call plot_runs,$(1),ddpg ddpg_per_ger,objects,$(2)fig2_)
	$(call plot_runs,$(1),ddpg ddpg_per ddpg_per_ger,curves,$(2)fig3_ddpg_)
	$(call plot_runs,$(1),ddpg ddpg_her,curves,$(2)fig4_her_)
	$(call plot_runs,$(1),ddpg_per_ger,rewards,$(2)fig5_)
	$(call plot_runs,$(1),ddpg_per_ger $(BEYOND),curves,$(2)beyond_,$(BEYOND))
endef
study_runs = $(strip $(foreach m,$(1),$(wildcard $(STUDY)/$(m)/seed*/)))
figures: $(STAMP)
	$(call report_figures,study_runs,)
	$(KUKA) plot $(STUDY)/ddpg_per_ger_3d/seed*/ $(GER3D)/ddpg_per_ger_3d/seed*/ --group --figures curves --prefix ger3d_ \
		--out $(FIGURES)
	$(KUKA) plot $(SHIPPED)/recipe/seed*/ --figures curves,objects --prefix shipped_ --out $(FIGURES)

# The README's clip: the shipped policy's first evaluation episodes on held-out objects, rendered on the
# CPU (kuka_rl/video.py), kept under 2 MB.
VIDEO_EPISODES ?= 4
video: $(STAMP)
	$(KUKA) evaluate --checkpoint shipped --split test --episodes $(VIDEO_EPISODES) \
		--video docs/figures/shipped_grasps.gif --video-episodes $(VIDEO_EPISODES) --video-size 320x240 \
		--frames-per-action 3 --video-fps 10
	@size=$$(stat -c %s docs/figures/shipped_grasps.gif); test $$size -lt 2000000 \
		|| { echo "docs/figures/shipped_grasps.gif is $$size bytes, over 2 MB"; exit 1; }

demo: $(STAMP)
	$(VENV)/bin/kuka_rl demo

# Two pytest-xdist workers; the ROS 2 tests give each worker its own ROS_DOMAIN_IDs (tests/conftest.py).
test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q -n 2 --dist loadgroup

lint: $(STAMP)
	$(VENV)/bin/ruff check .

bench: $(STAMP)
	$(PY) bench/env_throughput.py

clean:
	rm -rf $(VENV) build *.egg-info
