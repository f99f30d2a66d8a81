# npc-sdk developer commands. `make test` and `make demo` set up .venv themselves.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
DEMO_OUT ?= demo-out

.PHONY: test demo bench lint format setup clean

$(STAMP): pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[all,dev]'
	@touch $(STAMP)

setup: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

# The main job on the embedded default scene. Today: render the city, play scripted episodes in it,
# and show the two-level controller's jump timeline. (Training arrives with the A3C issue.)
demo: $(STAMP)
	@mkdir -p $(DEMO_OUT)
	$(VENV)/bin/npc-sdk scene render city -o $(DEMO_OUT)/city.png
	$(VENV)/bin/npc-sdk scene render city --episode greedy --difficulty easy --seed 1 \
		-o $(DEMO_OUT)/episode_easy.png --save-episode $(DEMO_OUT)/episode_easy.json
	$(VENV)/bin/npc-sdk scene render city --episode greedy --difficulty hard --seed 3 \
		-o $(DEMO_OUT)/episode_hard.png --save-episode $(DEMO_OUT)/episode_hard.json
	$(VENV)/bin/npc-sdk anim simulate --commands 0,0,4,0,5,2,2,0 --hold 0.6 --dt 0.02 \
		--plot $(DEMO_OUT)/anim_timeline.png --summary
	@echo "demo pictures in $(DEMO_OUT)/"

bench: $(STAMP)
	$(PY) bench/sim_throughput.py

clean:
	rm -rf $(VENV) $(DEMO_OUT) .pytest_cache .ruff_cache
