# The two README commands: `make demo` (set up, build the sample library and its index, create
# an API key and serve them; `make demo PORT=8080` for another port) and `make test` (the
# self-contained tests). `make test-data` runs the real-data tier.
PYTHON ?= python3
PORT ?= 8000
VENV := .venv
BIN := $(VENV)/bin
SAMPLE := var/sample
ONE_PERFORMER := var/sample-one-performer
INDEX := var/index

.PHONY: setup demo demo-library test test-data lint clean

$(BIN)/mocap: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	@touch $@

# The viewer's three.js (package.json), served by the API from node_modules/ (docs/viewer.md).
node_modules/.package-lock.json: package-lock.json
	npm ci --no-audit --no-fund
	@touch $@

setup: $(BIN)/mocap node_modules/.package-lock.json

demo: demo-library
	@test -s var/demo-key || $(BIN)/mocap keys create --name demo --scope search \
		--scope ingest --scope jobs --scope admin --token-file var/demo-key > /dev/null
	@echo "API key (also in var/demo-key): $$(cat var/demo-key)"
	@echo "serving http://127.0.0.1:$(PORT) (Ctrl-C stops): the viewer is http://127.0.0.1:$(PORT)/;"
	@echo "try the curl search in the README"
	$(BIN)/mocap serve --index $(INDEX) --port $(PORT)

demo-library: setup
	$(BIN)/mocap sample-data $(SAMPLE) --clips-per-class 6 --seed 0
	$(BIN)/mocap info $(SAMPLE)
	$(BIN)/mocap plot $(SAMPLE)/walk_00.bvh --out $(SAMPLE)/walk_00.png
	$(BIN)/mocap index build $(SAMPLE) --index $(INDEX) --labels $(SAMPLE)/labels.csv
	$(BIN)/mocap search $(SAMPLE)/wave_03.bvh --index $(INDEX) -k 10
	@# Six walks of one performer (synthesis trains on one skeleton; the library's performers
	@# differ), tagged one-performer: the viewer's Synthesis page can take them from the library.
	$(BIN)/mocap synth sample-data $(ONE_PERFORMER) --label walk --clips 6 --seed 7
	$(BIN)/mocap index add $(ONE_PERFORMER) --index $(INDEX) --tag one-performer

# Both cores: pytest-xdist runs test files side by side (a file's tests stay on one worker, so
# module fixtures such as a built index are made once), longest files first (tests/conftest.py);
# TEST_WORKERS=0 runs them in-process.
TEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder --durations=15

test: setup lint
	$(PYTEST) -m "not data"

test-data: setup
	$(PYTEST) -m data

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) var .pytest_cache .mypy_cache .ruff_cache .hypothesis
