# The two set-up commands of the README: `make demo` and `make test`.
# Each creates .venv on first use (Python >= 3.11 and pip access to PyPI are all it needs).

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    := out

.PHONY: demo test test-fast test-other-cpu bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[report]"
	touch $@

# The test extras install from constraints/test.txt: versions known to pass (upgraded on purpose).
$(VENV)/.installed-test: pyproject.toml constraints/test.txt | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test,bench,distributed,report,robots]" -c constraints/test.txt
	touch $@ $(VENV)/.installed

demo: $(VENV)/.installed
	mkdir -p $(OUT)
	$(BIN)/admittance design --save $(OUT)/design.json
	@echo "wrote $(OUT)/design.json"
	$(BIN)/admittance simulate --out $(OUT)
	$(BIN)/admittance export --rate 1000 --out $(OUT)/controller
	$(BIN)/admittance export --rate 1000 --out $(OUT)/controller --format json
	$(BIN)/admittance report --out $(OUT)/report.html

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

# The edit-test loop: every test not marked slow (under 30 s); `make test` and CI run everything.
test-fast: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -m "not slow"

# The fast subset again under another CPU's BLAS kernels (scripts/other_coretype.py): CI runs it after
# `make test`, so that a result decided by this machine's rounding is caught before it lands.
test-other-cpu: $(VENV)/.installed-test
	OPENBLAS_CORETYPE=$$($(BIN)/python scripts/other_coretype.py) $(BIN)/python -m pytest -q -m "not slow"

bench: $(VENV)/.installed-test
	mkdir -p $(OUT)
	$(BIN)/python benchmarks/run.py

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .hypothesis .mypy_cache .ruff_cache
