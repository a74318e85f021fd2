# Two commands do everything from a fresh clone: `make demo` and `make test`.
# `make lint` runs ruff; CI (.ci/run) runs it before the tests.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test,bench,lint]'
	# Byte-compile now: every autopilot process imports the 1.8 MB generated MAVLink
	# dialect, which costs 0.25 s and 70 MB of peak memory per process when compiled on
	# import (e.g. where PYTHONDONTWRITEBYTECODE is set) and 0.02 s / 20 MB from bytecode.
	$(PY) -m compileall -q messages autopilot sitl gcs_tools
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m sitl.demo --out runs/$$(date -u +%Y%m%dT%H%M%SZ)

test: $(STAMP)
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

bench: $(STAMP)
	$(PY) -m tests.benchmarks.bench_fleet

clean:
	rm -rf runs .pytest_cache
