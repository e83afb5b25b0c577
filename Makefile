# Two commands on a fresh machine: `make demo` and `make test`.
# Each creates .venv with Python 3.11 if missing and installs the pinned
# dependencies from requirements.txt, then the project itself (editable).

PYTHON ?= python3.11
VENV   := .venv
STAMP  := $(VENV)/.installed
# Blender 3.4+ binary for the tests marked blender and ui (Debian's package; .ci/run installs it).
BLENDER ?= /usr/bin/blender

# The Blender extension. The version lives in pyproject.toml; the add-on's
# manifest (version, wheel name) and bl_info must agree, which `extension` checks.
VERSION     := $(shell sed -n 's/^version = "\([^"]*\)"$$/\1/p' pyproject.toml | head -n 1)
WHEEL       := cubefilt_core-$(VERSION)-py3-none-any.whl
EXT_ZIP     := dist/cubefilt-$(VERSION).zip
LEGACY_ZIP  := dist/cubefilt-$(VERSION)-legacy.zip
COMMA       := ,
# Blender's extension builder, as the bpy wheel carries it (lazy: the venv may not exist yet)
BLENDER_EXT  = $(firstword $(wildcard $(VENV)/lib/python3*/site-packages/bpy/*/scripts/addons_core/bl_pkg/cli/blender_ext.py))

.PHONY: demo test test-fast bench clean extension

$(STAMP): requirements.txt pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/cubefilt demo --out out

# Everything this machine can run: tests needing the blender binary or Xvfb skip without them, and the
# summary names them and what to install (.ci/run installs both and sets CUBEFILT_REQUIRE_ALL=1, which
# turns such a skip into a failure). The slowest tests are listed at the end.
test: $(STAMP)
	CUBEFILT_BLENDER=$(BLENDER) $(VENV)/bin/python -m pytest --durations=15

# The core in under a minute: no renders, no Blender binary, no Xvfb, nothing slow.
test-fast: $(STAMP)
	$(VENV)/bin/python -m pytest -m "not slow and not render and not blender and not ui"

bench: $(STAMP)
	$(VENV)/bin/cubefilt bench --out out/bench

# addon/wheels/<WHEEL> (the core as a pure-Python wheel), $(EXT_ZIP) (validated) and $(LEGACY_ZIP).
# (tests/test_extension.py runs this in a copy of the tree with STAMP= VENV=<this venv>.)
extension: $(STAMP)
	@grep -qx 'version = "$(VERSION)"' addon/blender_manifest.toml || { echo "make extension:" \
	  "addon/blender_manifest.toml must say version = \"$(VERSION)\" (pyproject.toml's version)" >&2; exit 1; }
	@grep -qF '"./wheels/$(WHEEL)"' addon/blender_manifest.toml || { echo "make extension:" \
	  "addon/blender_manifest.toml's wheels must be [\"./wheels/$(WHEEL)\"]" >&2; exit 1; }
	@grep -qF '"version": ($(subst .,$(COMMA) ,$(VERSION)))' addon/__init__.py || { echo "make extension:" \
	  "bl_info in addon/__init__.py must say \"version\": ($(subst .,$(COMMA) ,$(VERSION)))" >&2; exit 1; }
	@test -n "$(BLENDER_EXT)" || { echo "make extension: blender_ext.py not found in the bpy wheel of $(VENV)" >&2; exit 1; }
	rm -rf build addon/wheels $(EXT_ZIP)
	mkdir -p addon/wheels dist
	$(VENV)/bin/python -m pip wheel --quiet --disable-pip-version-check --no-deps -w addon/wheels .
	test -f addon/wheels/$(WHEEL)
	$(VENV)/bin/python $(BLENDER_EXT) build --source-dir addon --output-dir dist
	$(VENV)/bin/python $(BLENDER_EXT) validate $(EXT_ZIP)
	# the same files under a top-level cubefilt/ folder: the zip layout Blender 3.4-4.1 installs as a legacy add-on
	rm -rf build/legacy $(LEGACY_ZIP) && mkdir -p build/legacy/cubefilt
	$(VENV)/bin/python -m zipfile -e $(EXT_ZIP) build/legacy/cubefilt
	cd build/legacy && $(abspath $(VENV))/bin/python -m zipfile -c $(abspath $(LEGACY_ZIP)) cubefilt

clean:
	rm -rf $(VENV) out build dist addon/wheels *.egg-info
