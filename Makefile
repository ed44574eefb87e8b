# Two set-up commands: `make demo` and `make test`. Both create .venv first, from the
# committed lock of the tested versions (constraints.txt), so a fresh machine gets the
# set the suite passed on. `make test-latest` runs the suite against the newest
# releases instead (what a plain `pip install` gives a user); `make lock` re-pins.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
LOCK := constraints.txt
LATEST_VENV := .venv-latest
LOCK_VENV := .venv-lock
# torch 2.13.0 is pinned only for the install here (a CPU build lies on this
# machine's disk; other releases download GBs of CUDA wheels); the package itself
# accepts any torch>=2.1, and the lock leaves torch to this pin.
TORCH_PIN ?= torch==2.13.0
PIP := -m pip install -q --disable-pip-version-check

.PHONY: setup lint test test-fast test-latest demo lock clean

# The lock pins pip, setuptools and wheel too; hpr is then built with the locked
# setuptools (--no-build-isolation), not whatever release is newest that day.
$(BIN)/.installed: pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python $(PIP) -c $(LOCK) pip setuptools wheel
	$(BIN)/python $(PIP) -c $(LOCK) "$(TORCH_PIN)"
	$(BIN)/python $(PIP) -c $(LOCK) --no-build-isolation -e ".[test]"
	touch $@

setup: $(BIN)/.installed

# The linter first (seconds): the locked ruff, with the rules in pyproject.toml.
# test-latest leaves it out, so a new ruff release's style changes cannot fail a run.
test: setup lint
	$(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

# A new environment every time, with the newest release of every dependency the
# registry offers (torch excepted: held at TORCH_PIN by a constraint, or the eager
# upgrade would fetch the newest CUDA build). It prints how the versions differ from
# the lock before running the suite.
test-latest:
	rm -rf $(LATEST_VENV)
	$(PYTHON) -m venv $(LATEST_VENV)
	$(LATEST_VENV)/bin/python $(PIP) --upgrade pip setuptools wheel
	echo "$(TORCH_PIN)" > $(LATEST_VENV)/torch-pin.txt
	$(LATEST_VENV)/bin/python $(PIP) -c $(LATEST_VENV)/torch-pin.txt "$(TORCH_PIN)"
	$(LATEST_VENV)/bin/python $(PIP) -c $(LATEST_VENV)/torch-pin.txt --upgrade --upgrade-strategy eager -e ".[test]"
	$(LATEST_VENV)/bin/python .ci/lock_diff.py $(LOCK)
	$(LATEST_VENV)/bin/python -m pytest -q -p no:cacheprovider

# Re-pin: the newest releases in a new environment, written to constraints.txt.
# Run `make test` (and commit the lock) only once it passes on them.
lock:
	rm -rf $(LOCK_VENV)
	$(PYTHON) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python $(PIP) --upgrade pip setuptools wheel
	$(LOCK_VENV)/bin/python $(PIP) "$(TORCH_PIN)"
	$(LOCK_VENV)/bin/python $(PIP) -e ".[test]"
	$(LOCK_VENV)/bin/python .ci/lock_diff.py --write $(LOCK)
	rm -rf $(LOCK_VENV)

demo: setup
	$(BIN)/hpr demo

clean:
	rm -rf $(VENV) $(LATEST_VENV) $(LOCK_VENV) build *.egg-info
