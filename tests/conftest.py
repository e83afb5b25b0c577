"""Shared pytest fixtures, and the test tiers.

Markers (pyproject.toml): ``blender`` needs the real ``blender`` binary
(Debian's 3.4.1 at /usr/bin/blender, or $CUBEFILT_BLENDER), ``ui`` needs Xvfb
(``xvfb-run``) as well, ``render`` renders with Cycles (under the bpy module),
``slow`` takes a second or more. On a machine without the binary or Xvfb,
their tests are skipped and the summary says, in one line, which and what to
install. With ``CUBEFILT_REQUIRE_ALL=1`` (`.ci/run` sets it) such a skip is a
failure instead, so CI cannot go green by skipping.
"""

from __future__ import annotations

import os
import shutil

import pytest

#: Set (to anything but "" or "0") by .ci/run: a missing blender binary or Xvfb fails the tests that need them.
REQUIRE_ALL_ENV = "CUBEFILT_REQUIRE_ALL"

#: What to install for the tests that skip.
INSTALL = ("apt-get install --no-install-recommends blender python3-numpy xvfb xauth "
           "(or make test BLENDER=/path/to/blender)")

_SKIPPED: dict[str, list[str]] = {}


def blender_buffer(img, alpha: float = 0.5):
    """What `Image.pixels.foreach_get` gives for a top-down (H, W, 3) float32 image: RGBA (alpha `alpha`), the
    bottom row first, flat: the raw buffer the add-on hands the blur (`cubefilt_core.service.source.RawLayout`)."""
    import numpy as np

    rgba = np.concatenate([img, np.full(img.shape[:2] + (1,), alpha, np.float32)], axis=2)
    return np.ascontiguousarray(rgba[::-1]).ravel()


def blender_path() -> str:
    """The blender binary the tests run: $CUBEFILT_BLENDER, else /usr/bin/blender."""
    return os.environ.get("CUBEFILT_BLENDER", "/usr/bin/blender")


def _missing(marker: str) -> str | None:
    """Why tests with this marker cannot run here, or None when they can."""
    blender = blender_path()
    if marker in ("blender", "ui") and not (os.path.isfile(blender) and os.access(blender, os.X_OK)):
        return f"needs the blender binary ({blender} not found)"
    if marker == "ui" and shutil.which("xvfb-run") is None:
        return "needs Xvfb (xvfb-run not found)"
    return None


def pytest_runtest_setup(item: pytest.Item) -> None:
    for marker in ("blender", "ui"):
        if item.get_closest_marker(marker) is None:
            continue
        why = _missing(marker)
        if why is None:
            continue
        if os.environ.get(REQUIRE_ALL_ENV, "") not in ("", "0"):
            pytest.fail(f"{why}, and {REQUIRE_ALL_ENV} is set: install it: {INSTALL}", pytrace=False)
        _SKIPPED.setdefault(why, []).append(item.nodeid.split("::")[0])
        pytest.skip(f"{why}: {INSTALL}")


def pytest_terminal_summary(terminalreporter) -> None:
    for why, where in _SKIPPED.items():
        files = ", ".join(sorted(set(where)))
        terminalreporter.write_line(
            f"cubefilt: skipped {len(where)} test(s) in {files}: {why}; to run them: {INSTALL}", yellow=True
        )


@pytest.fixture(scope="session")
def studio_hdri_dir() -> str:
    """Folder of Blender's CC0 studio-light HDRIs (1024x512 equirect EXRs), from the bpy wheel."""
    from cubefilt_core.data import studio_hdri

    forest = studio_hdri("forest")
    assert forest is not None, "bpy must be installed (requirements.txt): its wheel carries the studio HDRIs"
    return str(forest.parent)


@pytest.fixture
def small_equirect(tmp_path):
    """(path, pixels) of a random 64 x 32 RGB equirect written as EXR (values 0.1 .. 1.1)."""
    import numpy as np

    from cubefilt_core.imageio import write_image

    img = np.random.default_rng(0).random((32, 64, 3)).astype(np.float32) + 0.1
    path = tmp_path / "sky.exr"
    write_image(path, img)
    return path, img
