# The two set-up commands: `make demo` and `make test`. Each creates its environment on first use:
# .venv-core holds the core install (no torch), .venv everything ([dev]: learn, sfm, test tools).
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
CORE := .venv-core
CORE_BIN := $(CORE)/bin
CORE_STAMP := $(CORE)/.installed
PYTEST := -m pytest -q -n 2 --dist loadfile

.PHONY: demo test test-core test-learn lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --no-cache-dir --upgrade pip
	$(BIN)/python -m pip install --quiet --no-cache-dir -e '.[dev]'
	touch $(STAMP)

# The core and the core tests' tools: no torch, which the recipe checks.
$(CORE_STAMP): pyproject.toml
	test -x $(CORE_BIN)/python || $(PYTHON) -m venv $(CORE)
	$(CORE_BIN)/python -m pip install --quiet --no-cache-dir --upgrade pip
	$(CORE_BIN)/python -m pip install --quiet --no-cache-dir -e '.[test]'
	@$(CORE_BIN)/python -c "import importlib.util, sys; \
	sys.exit('$(CORE) has torch: the core must install without it' \
	if importlib.util.find_spec('torch') else 0)"
	touch $(CORE_STAMP)

demo: $(CORE_STAMP)
	$(CORE_BIN)/radioguide demo --overwrite

# The core tests without torch, then the learned methods' tests with everything. Two workers,
# a test file each at a time (module fixtures are built once): most tests use one core, and CI
# has two. pytest's exit 5 (no tests collected) fails too: a suite that ran nothing proves nothing.
test: test-core test-learn

test-core: $(CORE_STAMP)
	@$(CORE_BIN)/python $(PYTEST) -m "not learn"; status=$$?; \
	if [ $$status -eq 5 ]; then echo "make test: pytest collected no core tests" >&2; fi; \
	exit $$status

test-learn: $(STAMP)
	@$(BIN)/python $(PYTEST) -m learn; status=$$?; \
	if [ $$status -eq 5 ]; then echo "make test: pytest collected no learn tests" >&2; fi; \
	exit $$status

lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/mypy src

clean:
	rm -rf $(VENV) $(CORE) build *.egg-info src/*.egg-info
