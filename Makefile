# Two commands on a fresh machine: `make demo` and `make test`.
# Each creates .venv with Python 3.11 if missing and installs the pinned
# dependencies from requirements.txt, then the project itself (editable).

PYTHON ?= python3.11
VENV   := .venv
STAMP  := $(VENV)/.installed

.PHONY: demo test bench clean

$(STAMP): requirements.txt pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cubefilt demo --out out

test: $(STAMP)
	$(VENV)/bin/python -m pytest

bench: $(STAMP)
	$(VENV)/bin/cubefilt bench --out out/bench

clean:
	rm -rf $(VENV) out build dist *.egg-info
