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

# The compatibility matrix (`make test-matrix`, also run by .ci/run): one virtual environment per Blender LTS
# as the bpy module, pinned in requirements/bpy<version>.txt, and the core alone at its floor (Python 3.10,
# NumPy 1.23: requirements/core-3.10.txt). bpy 5.2 needs Python 3.13 (pyenv's first, else python3.13 on PATH).
PYTHON310 ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.10*/bin/python3.10) $(shell command -v python3.10))
PYTHON313 ?= $(firstword $(wildcard $(HOME)/.pyenv/versions/3.13*/bin/python3.13) $(shell command -v python3.13))
MATRIX    := bpy4.2 bpy4.5 bpy5.2 core3.10
python_for = $(if $(filter bpy5.2,$(1)),$(PYTHON313),$(if $(filter core3.10,$(1)),$(PYTHON310),$(PYTHON)))
# The core's fast tier, and the add-on's tests (marker addon: under bpy, run under every bpy).
FAST_TESTS  := -m "not slow and not render and not blender and not ui"
ADDON_TESTS := -m "addon and not blender and not ui"
# Without bpy: the fast tier less the files that import bpy (or tomllib, Python 3.11+) at the top.
CORE_ONLY   := -m "not slow and not render and not blender and not ui and not addon" --ignore=tests/test_addon.py \
               --ignore=tests/test_animated.py --ignore=tests/stress/test_addon_stress.py --ignore=tests/test_extension.py
STUDIO_HDRIS = $(abspath $(dir $(firstword $(wildcard $(VENV)/lib/python3*/site-packages/bpy/*/datafiles/studiolights/world/forest.exr))))

.PHONY: demo test test-fast test-matrix bench clean extension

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

# Blender 4.2, 4.5 and 5.2 LTS as the bpy module (Python 3.11, 3.11, 3.13; NumPy 2.4, 1.26, 2.5): the add-on's
# tests under each; the core's fast tier under NumPy 2.5 and under Python 3.10 with NumPy 1.23; the bench's
# cases under NumPy 1.23 and 2.5 against the main environment's 1.26, to a float32 result's last bit and a float64
# one's 1e-12 (tests/numpy_compat.py).
test-matrix: $(STAMP) $(foreach v,$(MATRIX),.venv-$(v)/.installed)
	@for v in bpy4.2 bpy4.5 bpy5.2; do \
	  echo "== the add-on under $$v"; \
	  .venv-$$v/bin/python -m pytest -q -p no:cacheprovider $(ADDON_TESTS) || exit 1; \
	done
	@echo "== the core's fast tier under Python 3.13 and NumPy 2.5"
	.venv-bpy5.2/bin/python -m pytest -q -p no:cacheprovider $(FAST_TESTS)
	@echo "== the core's fast tier under Python 3.10 and NumPy 1.23"
	CUBEFILT_STUDIO_HDRIS=$(STUDIO_HDRIS) .venv-core3.10/bin/python -m pytest -q -p no:cacheprovider $(CORE_ONLY)
	@echo "== the bench's cases under NumPy 1.26, 2.5 and 1.23"
	mkdir -p out/numpy_compat
	$(VENV)/bin/python tests/numpy_compat.py run out/numpy_compat/numpy1.26.npz
	.venv-bpy5.2/bin/python tests/numpy_compat.py run out/numpy_compat/numpy2.5.npz
	.venv-core3.10/bin/python tests/numpy_compat.py run out/numpy_compat/numpy1.23.npz
	$(VENV)/bin/python tests/numpy_compat.py compare out/numpy_compat/numpy1.26.npz out/numpy_compat/numpy2.5.npz
	$(VENV)/bin/python tests/numpy_compat.py compare out/numpy_compat/numpy1.26.npz out/numpy_compat/numpy1.23.npz

.venv-%/.installed: requirements/%.txt pyproject.toml
	@test -n "$(call python_for,$*)" || { echo "make test-matrix: no Python found for .venv-$*" \
	  "(bpy5.2 needs python3.13, core3.10 python3.10: set PYTHON313= or PYTHON310=/path/to/python)" >&2; exit 1; }
	test -x .venv-$*/bin/python || $(call python_for,$*) -m venv .venv-$*
	.venv-$*/bin/python -m pip install --quiet --disable-pip-version-check -r requirements/$*.txt
	.venv-$*/bin/python -m pip install --quiet --disable-pip-version-check --no-deps -e .
	touch $@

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
	rm -rf $(VENV) $(foreach v,$(MATRIX),.venv-$(v)) out build dist addon/wheels *.egg-info
