"""The test tiers (tests/conftest.py): a test needing the blender binary skips without it, unless
CUBEFILT_REQUIRE_ALL."""

from __future__ import annotations

from pathlib import Path

pytest_plugins = ["pytester"]

CONFTEST = Path(__file__).with_name("conftest.py")

NEEDS_BLENDER = """
import pytest

@pytest.mark.blender
def test_needs_the_binary():
    pass

def test_plain():
    pass
"""


def _run(pytester, monkeypatch, require_all: str | None):
    pytester.makeconftest(CONFTEST.read_text())
    pytester.makeini("[pytest]\nmarkers =\n    blender: b\n    ui: u\n")
    pytester.makepyfile(test_tier=NEEDS_BLENDER)
    monkeypatch.setenv("CUBEFILT_BLENDER", "/nonexistent/blender")
    if require_all is None:
        monkeypatch.delenv("CUBEFILT_REQUIRE_ALL", raising=False)
    else:
        monkeypatch.setenv("CUBEFILT_REQUIRE_ALL", require_all)
    return pytester.runpytest_subprocess("-p", "no:cacheprovider")


def test_without_the_binary_the_test_skips_and_the_summary_says_what_to_install(pytester, monkeypatch):
    result = _run(pytester, monkeypatch, None)
    result.assert_outcomes(passed=1, skipped=1)
    result.stdout.fnmatch_lines(["*cubefilt: skipped 1 test(s) in test_tier.py: needs the blender binary "
                                 "(/nonexistent/blender not found); to run them: apt-get install*blender*"])


def test_require_all_turns_the_skip_into_a_failure(pytester, monkeypatch):
    result = _run(pytester, monkeypatch, "1")
    result.assert_outcomes(passed=1, errors=1)  # failed in its setup: the run fails
    result.stdout.fnmatch_lines(["*needs the blender binary*CUBEFILT_REQUIRE_ALL is set*"])
    assert result.ret == 1
