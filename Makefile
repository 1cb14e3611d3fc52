# The two README commands: `make demo` (set up, build the sample library and its index, create
# an API key and serve them; `make demo PORT=8080` for another port) and `make test` (the
# self-contained tests). `make test-data` runs the real-data tier.
PYTHON ?= python3
PORT ?= 8000
VENV := .venv
BIN := $(VENV)/bin
SAMPLE := var/sample
INDEX := var/index

.PHONY: setup demo demo-library test test-data lint clean

$(BIN)/mocap: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	@touch $@

setup: $(BIN)/mocap

demo: demo-library
	@test -s var/demo-key || $(BIN)/mocap keys create --name demo --scope search \
		--scope ingest --scope jobs --scope admin --token-file var/demo-key > /dev/null
	@echo "API key (also in var/demo-key): $$(cat var/demo-key)"
	@echo "serving http://127.0.0.1:$(PORT) (Ctrl-C stops); try the curl search in the README"
	$(BIN)/mocap serve --index $(INDEX) --port $(PORT)

demo-library: setup
	$(BIN)/mocap sample-data $(SAMPLE) --clips-per-class 6 --seed 0
	$(BIN)/mocap info $(SAMPLE)
	$(BIN)/mocap plot $(SAMPLE)/walk_00.bvh --out $(SAMPLE)/walk_00.png
	$(BIN)/mocap index build $(SAMPLE) --index $(INDEX) --labels $(SAMPLE)/labels.csv
	$(BIN)/mocap search $(SAMPLE)/wave_03.bvh --index $(INDEX) -k 10

test: setup lint
	$(BIN)/python -m pytest -m "not data" -q

test-data: setup
	$(BIN)/python -m pytest -m data -q

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) var .pytest_cache .mypy_cache .ruff_cache .hypothesis
