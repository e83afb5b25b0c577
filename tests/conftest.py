"""Shared pytest fixtures."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def studio_hdri_dir() -> str:
    """Folder of Blender's CC0 studio-light HDRIs (1024x512 equirect EXRs), from the bpy wheel."""
    import importlib.util

    spec = importlib.util.find_spec("bpy")
    assert spec is not None and spec.origin, "bpy must be installed (requirements.txt)"
    folder = os.path.join(os.path.dirname(spec.origin), "5.0", "datafiles", "studiolights", "world")
    assert os.path.isdir(folder), f"studio HDRIs not found at {folder}"
    return folder
