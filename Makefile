# `make demo` runs the quickstart; `make test` runs linter + type checker + tests.
# Both create .venv on first use and reinstall only when pyproject.toml changes.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.goalrl-installed

.PHONY: demo test lint typecheck pytest installed results-check install browser clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first: the local CPU build, so pip does not resolve a multi-GB CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[dev,dist,study]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/goalrl quickstart --out demo-output

lint: $(STAMP)
	$(BIN)/ruff check goalrl tests recipes bench
	$(BIN)/lint-imports  # the layer and engine contracts in pyproject.toml

typecheck: $(STAMP)
	$(BIN)/mypy goalrl

# The study's browser test drives Debian's Chromium through Playwright (never `playwright install`);
# it fails without /usr/bin/chromium, so a failed install stops here with what to do.
browser:
	@test -x /usr/bin/chromium || { \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) \
	  || { echo "make: could not install chromium (needs root and Debian's apt): run" \
	            "'apt-get install chromium' as root, then make test again" >&2; exit 1; }; }

# The built wheel, installed outside the checkout, runs the quickstart and serves the study.
installed: $(STAMP)
	bash tests/check_installed_wheel.sh

pytest: $(STAMP) browser
	$(BIN)/python -m pytest -q

# every results/*.json's recorded code still hashes the same (legacy files: results/LEGACY.txt);
# results/column/ holds the stability tables rerun on column towers (goalrl.experiments.generator_tables);
# results/views-data/ the camera-view study at 4000 scenes per group, results/resolution-data/ and
# results/resolution-seed1/ the resolution study at 4000 scenes and with training seed 1 (docs/vision.md);
# results/group-camera/ the stability tables through the group camera, results/baxter-four-engines/
# the Baxter recipe's own policies judged by all four engines (docs/robot.md); results/camera-study/
# the views recipe once per seed and their merge (goalrl.experiments.camera_study, docs/vision.md);
# results/shape-split/ the unseen recipe on the held-out split by shape (env v1, docs/agents.md)
results-check: $(STAMP)
	$(BIN)/python -m goalrl.results --check
	$(BIN)/python -m goalrl.results --check --results results/column
	$(BIN)/python -m goalrl.results --check --results results/views-data
	$(BIN)/python -m goalrl.results --check --results results/resolution-data
	$(BIN)/python -m goalrl.results --check --results results/resolution-seed1
	$(BIN)/python -m goalrl.results --check --results results/group-camera
	$(BIN)/python -m goalrl.results --check --results results/baxter-four-engines
	$(BIN)/python -m goalrl.results --check --results results/shape-split
	for s in 0 1 2; do $(BIN)/python -m goalrl.results --check --results results/camera-study/s$$s || exit 1; done
	$(BIN)/python -m goalrl.experiments.camera_study --check
	$(BIN)/python -m goalrl.experiments.generator_tables --check
	$(BIN)/python -m goalrl.experiments.generator_tables --cameras --check

test: lint typecheck results-check pytest installed

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache
