# npc-sdk developer commands. `make test` and `make demo` set up .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
DEMO_OUT ?= demo-out

.PHONY: test demo bench lint typecheck format setup recast clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[all,dev]'
	@touch $(STAMP)

setup: $(STAMP)

# The recast route source's shim over Recast/Detour (needs g++ and Debian's librecast-dev; without
# them this says which package to install). Built into $NPC_SDK_CACHE/recast, else on first use.
recast: $(STAMP)
	$(PY) -c "from npc_sdk.sim_reference.recast import library; print('Recast shim:', library())"

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# The package says "Typing :: Typed": mypy checks it (settings in pyproject.toml, [tool.mypy]).
typecheck: $(STAMP)
	$(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

# The main job on the embedded default scene. First the product: the route-guided policy that ships in
# the package sends 6 NPCs to hard goals across the city through the runtime, up to 3 props on each route
# (demo-out/play.png, one zoomed panel per NPC), then 6 NPCs through the hand-authored office level with
# crates in its doorways and corridors (demo-out/play_office.png). Its test phase on 30 office episodes
# next to A* on the same stale route and A* that knows the props (demo-out/test_success.png, two episode
# pictures in demo-out/eval_guided/). Then a short training run of the paper's base preset (progress
# bar), its test phase next to A*, its training curve and ONNX export (demo-out/base_*); the city map;
# the two-level controller's jump timeline. 3.5 min on 2 cores once .venv exists (README, "The two
# commands", says where the time goes).
# The full trainings:
#   .venv/bin/npc-sdk train --preset guided --out runs/guided   (the shipped policy's recipe)
#   .venv/bin/npc-sdk train --preset base --out runs/base       (the paper's; resumable with --resume)
DEMO_EPISODES ?= 300
DEMO_LEVEL ?= bench/levels/office.json
DEMO_PROPS := --difficulty hard --props 3 --obstacles 0 --prop-layout choke_cluster --scene $(DEMO_LEVEL)
demo: $(STAMP)
	@mkdir -p $(DEMO_OUT)
	$(VENV)/bin/npc-sdk play --npcs 6 --seconds 60 -o $(DEMO_OUT)/play.png
	$(VENV)/bin/npc-sdk play --scene $(DEMO_LEVEL) --prop-layout choke_cluster --npcs 6 --seconds 90 \
		-o $(DEMO_OUT)/play_office.png
	$(VENV)/bin/npc-sdk eval npc_sdk/policies/guided.onnx --episodes 30 $(DEMO_PROPS) --render 2 \
		--out $(DEMO_OUT)/eval_guided
	$(VENV)/bin/npc-sdk eval --agent astar-stale --episodes 30 $(DEMO_PROPS) --out $(DEMO_OUT)/eval_astar_stale
	$(VENV)/bin/npc-sdk eval --agent astar --episodes 30 $(DEMO_PROPS) --out $(DEMO_OUT)/eval_astar
	$(VENV)/bin/npc-sdk plot $(DEMO_OUT)/eval_guided $(DEMO_OUT)/eval_astar_stale $(DEMO_OUT)/eval_astar \
		-o $(DEMO_OUT)/test_success.png
	rm -rf $(DEMO_OUT)/base_run
	$(VENV)/bin/npc-sdk train --preset base --episodes $(DEMO_EPISODES) --max-minutes 3 --out $(DEMO_OUT)/base_run
	$(VENV)/bin/npc-sdk eval $(DEMO_OUT)/base_run --episodes 30 --difficulty easy --render 2 \
		--out $(DEMO_OUT)/base_eval
	$(VENV)/bin/npc-sdk eval --agent astar --episodes 30 --difficulty easy --out $(DEMO_OUT)/base_eval_astar
	$(VENV)/bin/npc-sdk plot $(DEMO_OUT)/base_run -o $(DEMO_OUT)/base_training_success.png
	$(VENV)/bin/npc-sdk plot $(DEMO_OUT)/base_eval $(DEMO_OUT)/base_eval_astar -o $(DEMO_OUT)/base_test_success.png
	$(VENV)/bin/npc-sdk export $(DEMO_OUT)/base_run -o $(DEMO_OUT)/base_policy.onnx
	$(VENV)/bin/npc-sdk scene render city -o $(DEMO_OUT)/city.png
	$(VENV)/bin/npc-sdk anim simulate --commands 0,0,4,0,5,2,2,0 --hold 0.6 --dt 0.02 \
		--plot $(DEMO_OUT)/anim_timeline.png --summary
	@echo "demo outputs in $(DEMO_OUT)/"

# Every benchmark, JSON to bench/results/. The training benchmark is resumable: each `make bench` trains
# for at most BENCH_TRAIN_MINUTES more (0 to skip), then reports where the run stands. The runtime
# benchmark uses that run's policy once it has one (its figures do not depend on the weights).
BENCH_TRAIN_MINUTES ?= 30
# LIMITS_CKPT=RUN/checkpoints/pretrained.pt also runs bench/imitation_limits.py on that network.
LIMITS_CKPT ?=
TRAIN_RUN := bench/results/train_to_success/run
bench: $(STAMP)
	$(PY) bench/sim_throughput.py
	@if [ "$(BENCH_TRAIN_MINUTES)" != "0" ]; then \
		$(PY) bench/train_to_success.py --minutes $(BENCH_TRAIN_MINUTES) --run $(TRAIN_RUN); fi
	@if [ -f $(TRAIN_RUN)/checkpoints/latest.pt ]; then \
		$(PY) bench/runtime_latency.py --run $(TRAIN_RUN); else $(PY) bench/runtime_latency.py; fi
	$(PY) bench/native.py --seconds 4
	$(PY) bench/small_policy.py
	$(PY) bench/ray_scaling.py
	@if [ -n "$(LIMITS_CKPT)" ]; then $(PY) bench/imitation_limits.py $(LIMITS_CKPT); fi
	$(PY) bench/summary.py --write docs/benchmarks.md

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache .ruff_cache
