# C2Dex — set-up, tests, demo, benchmarks, tables.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
C2DEX  := $(BIN)/c2dex

.PHONY: setup test test-all lint demo demo-toy hoi-metrics rl-eval arm-eval table-retarget table-e2e table-hoi \
	table-ablation tables export bench bench-engine bench-models \
	bench-synth bench-hoi bench-rl bench-retarget bench-reuse clean

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[ray,rl,dev,warp]'
	$(BIN)/python -c "from c2dex_flow.hand import load_human_hand; load_human_hand('anny')"
	touch $@

# the fast default set (slow tests are marked and deselected in pyproject.toml)
test: setup
	MUJOCO_GL=egl $(BIN)/python -m pytest -q; rc=$$?; \
	  if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; exit $$rc

test-all: setup
	MUJOCO_GL=egl $(BIN)/python -m pytest -q -m ""

lint: setup
	$(BIN)/ruff check c2dex_flow tasks datasets tests benchmarks examples

# the whole method on a small SynthHOI set: all four tables and every sequence's report, in the
# quick profile (fewer iterations, a smaller PPO / CEM budget; the table captions state the budget)
QUICK := --set hoi.iterations=300 --set retarget.solve.iterations=600 \
	--set sim.ppo.iterations=8 --set sim.env.num_envs=8 --set retarget.geort.fk_steps=400 \
	--set retarget.geort.ik_steps=300 --set retarget.geort.human_samples=5000 --set 'retarget.geort.sides=[right]' \
	--set sim.cem.samples=16 --set sim.cem.elites=4 --set sim.cem.iterations=2 --set sim.cem.horizon=12
# PROFILE=quick: the demo's budgets for `make tables|report|export` on what `make demo` computed
PROFILE ?= full
PROFILE_SETS = $(if $(filter quick,$(PROFILE)),$(QUICK),)
demo: setup
	$(C2DEX) synth --out data/synth --n 4 --seed 0 --difficulty medium
	MUJOCO_GL=egl $(C2DEX) run tables --dataset synth -j 2 $(QUICK)
	MUJOCO_GL=egl $(C2DEX) report --dataset synth -j 2 $(QUICK)
	@ls results/synth/table_*.md results/synth/index.html

# the engine alone, on the 4-task toy pipeline
demo-toy: setup
	$(BIN)/python examples/toy/make_data.py examples/toy/data 20
	cd examples/toy && ../../$(C2DEX) run all -j 2 && ../../$(C2DEX) status

bench: bench-engine bench-models bench-synth bench-hoi bench-retarget bench-rl bench-reuse

bench-engine: setup
	$(BIN)/python benchmarks/bench_engine.py

clean:
	rm -rf cache results data/synth examples/toy/cache examples/toy/results examples/toy/data examples/toy/compute.log

bench-models: setup
	$(BIN)/python benchmarks/bench_models.py

bench-synth: setup
	$(BIN)/python benchmarks/bench_synth.py

bench-hoi: setup
	$(BIN)/python benchmarks/bench_hoi.py

bench-rl: setup
	$(BIN)/python benchmarks/bench_rl.py $(BENCH_RL_ARGS)   # on a GPU machine: BENCH_RL_ARGS="--warp 4096"
# artifact reuse of the tables (issue 11): on the demo set, computed first if it is not
bench-reuse: setup
	test -d data/synth || $(C2DEX) synth --out data/synth --n 4 --seed 0 --difficulty medium
	MUJOCO_GL=egl $(C2DEX) run tables --dataset synth -j 2 $(QUICK)
	$(BIN)/python benchmarks/bench_reuse.py $(QUICK)
bench-retarget: setup
	$(BIN)/python benchmarks/bench_retarget.py

# the dev and test sets of docs/tuning.md (SynthHOI v2 medium; tune on dev only)
data/dev/.made: | setup
	$(C2DEX) synth --out data/dev --n 10 --seed 101 --difficulty medium && touch $@
data/test/.made: | setup
	$(C2DEX) synth --out data/test --n 30 --seed 202 --difficulty medium && touch $@

# HOI reconstruction judged against the truth (Table II numbers): full and w/o CC on the test set
hoi-metrics: setup data/test/.made
	$(C2DEX) run hoi-metrics --dataset synth_test --variant full --variant wo_cc -j 2
	@echo "results/synth_test/hoi_metrics.csv"

# execution in physics (issue 10): open-loop replay and residual PPO of the C2Dex trajectory of
# every sequence → results/$(DATASET)/rl_success.csv (docs/sim.md, docs/metrics.md)
DATASET ?= synth
rl-eval: setup
	MUJOCO_GL=egl $(C2DEX) run rl-eval --dataset $(DATASET) -j 2
	@echo "results/$(DATASET)/rl_success.csv"
# issue 25: the G1 arm carrying the Inspire (IK, simulated) → results/$(DATASET)/arm_success.csv
# (docs/arm.md); e.g. make arm-eval DATASET=synth3_accept5 ARM_ARGS='--seq seq_0000 seq_0001'
arm-eval: setup
	MUJOCO_GL=egl $(C2DEX) run arm-eval --dataset $(DATASET) -j 2 $(ARM_ARGS)
	@echo "results/$(DATASET)/arm_success.csv"

# Table III: C2Dex, DexPilot, AnyTeleop, GeoRT retargeted to the Inspire from the ground-truth HOI
# (the target runs its own variants: full, dexpilot, anyteleop, geort; docs/retarget.md)
table-retarget: setup
	$(C2DEX) run table-retarget --dataset $(DATASET) -j 2
	@echo "results/$(DATASET)/table_retarget.{csv,md,tex}"
# the paper's Tables I (end to end), II (HOI), IV (ablations), and all four (full profile; each table
# task spans its own variants: docs/metrics.md "Tables")
table-e2e table-hoi table-ablation tables: setup
	MUJOCO_GL=egl $(C2DEX) run $@ --dataset $(DATASET) -j 2 $(PROFILE_SETS)
	@ls results/$(DATASET)/table_*.md
# sequence reports (issue 11): per sequence an overlay video, contact heat map, error curves and a
# rerun recording under results/$(DATASET)/report/, then results/$(DATASET)/index.html embedding the
# tables found there (docs/report.md); `c2dex report --seq S` makes one sequence's
.PHONY: report
report: setup
	MUJOCO_GL=egl $(C2DEX) report --dataset $(DATASET) -j 2 $(PROFILE_SETS)

# a trajectory for the robot stack (issue 13, docs/export.md): one sequence's executed (residual-RL)
# result as a ROS 2 bag folder by default; STAGE=retargeted, FORMAT=csv|npz, STORAGE=mcap,
# EXPORT_ARGS='--mount g1 --force' pass through
VARIANT ?= full
STAGE   ?= executed
FORMAT  ?= rosbag2
STORAGE ?= sqlite3
EXT_rosbag2 :=
EXT_csv     := .csv
EXT_npz     := .npz
OUT ?= results/$(DATASET)/export/$(SEQ)_$(VARIANT)_$(STAGE)$(EXT_$(FORMAT))
export: setup
	@test -n "$(SEQ)" || { echo "usage: make export SEQ=<sequence> [DATASET=synth] [VARIANT=full] [STAGE=executed] [FORMAT=rosbag2] [OUT=...] [PROFILE=quick after make demo]"; exit 2; }
	@mkdir -p $(dir $(OUT))
	$(C2DEX) export --seq $(SEQ) --dataset $(DATASET) --variant $(VARIANT) --stage $(STAGE) \
	  --format $(FORMAT) --storage $(STORAGE) --out $(OUT) $(PROFILE_SETS) $(EXPORT_ARGS)
