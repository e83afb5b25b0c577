"""cubefilt for Blender: blur the world's HDRI with a lens's circle of confusion.

Thin glue over `cubefilt_core` (no decisions here that could be made without
bpy): `blurring` gathers a request from the scene and blurs it,
`interactive` runs it in a worker for the UI, `world_record` keeps the
world's record of its blur, `world_nodes` finds and rewires the world's
Environment Texture, `image_pixels` moves pixels between Blender images and
NumPy, `camera_view` reads what the scene camera sees, `storage` keeps the
results (packed, or files written on save); `properties`, `operators` and
`panels` are the UI.

Installs as a Blender extension (4.2+, `blender_manifest.toml`; the core
comes as a wheel) or as a legacy add-on (3.4-4.1, `bl_info`; the core is
found on sys.path or in the bundled wheel).
"""

bl_info = {
    "name": "cubefilt",
    "author": "cubefilt developers",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Properties > World > Depth of Field Blur",
    "description": "Blur the world HDRI by a lens's circle of confusion, correctly on the sphere",
    "category": "Lighting",
}


def _ensure_core() -> None:
    """Make `cubefilt_core` importable for a legacy install: the wheel in ./wheels is a zip sys.path can hold."""
    try:
        import cubefilt_core  # noqa: F401
    except ImportError:
        import glob
        import os
        import sys

        wheels = sorted(glob.glob(os.path.join(os.path.dirname(__file__), "wheels", "cubefilt_core-*.whl")))
        if not wheels:
            raise ImportError(
                "cubefilt needs the cubefilt_core package: install the extension zip built by `make extension`, "
                "or put cubefilt_core on Blender's Python path."
            ) from None
        sys.path.append(wheels[-1])


_ensure_core()

from . import operators, panels, properties, storage  # noqa: E402

_MODULES = (properties, storage, operators, panels)


def register() -> None:
    for module in _MODULES:
        module.register()


def unregister() -> None:
    for module in reversed(_MODULES):
        module.unregister()
