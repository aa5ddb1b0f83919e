# grasptk: the two commands are `make demo` and `make test`; each sets up .venv when missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast lint setup clean-venv

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev,ray]'
	@touch $(STAMP)

# Open3D's wheel links the system library libusb-1.0; install it when root, else say how.
setup: $(STAMP)
	@bash scripts/ensure-system-libs.sh $(BIN)/python

demo: setup
	$(BIN)/grasptk demo $(DEMO_ARGS)

test: setup
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

# the suite without the tests marked slow (a quicker loop while working; CI runs `make test`)
test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow" $(PYTEST_ARGS)

lint: setup
	$(BIN)/ruff check toolkit tests

clean-venv:
	rm -rf $(VENV)
