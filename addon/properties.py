"""The panel's settings, stored per world (`world.cubefilt`)."""

from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty

METHOD_ITEMS = [
    ("AUTO", "Auto", "The cheapest plan that meets the quality, checked against the exact filter"),
    ("EXACT", "Exact", "Continuous cap coverage at full resolution"),
    ("ANGULAR", "Angular Extent", "Texel-centre inclusion (CubeMapGen's filter, the paper's ФУМ)"),
    ("BLOCK", "Block", "The paper's adaptive block method (БМ), equal to Angular Extent"),
    ("IMITATION", "Imitation", "The paper's fast approximation (ИР): quick, visibly not a true disk"),
]

SCOPE_ITEMS = [
    ("BACKGROUND", "Background", "Camera rays see the blurred sky; lighting and reflections keep the sharp one (what a lens does)"),
    ("ALL", "All", "The world texture itself is blurred: lighting and reflections too"),
]


def alpha_property(**extra):
    return FloatProperty(
        name="Blur Angle",
        description="Full angle of the circle of confusion on the sky (degrees)",
        default=15.0, min=0.0001, max=180.0, soft_min=0.1, soft_max=60.0, precision=2, **extra,
    )


def method_property(**extra):
    return EnumProperty(name="Method", items=METHOD_ITEMS, default="AUTO", **extra)


def tolerance_property(**extra):
    return FloatProperty(
        name="Quality",
        description="Largest relative error (solid-angle weighted L1) Auto accepts; it measures its own result",
        default=0.005, min=1e-4, max=0.2, soft_max=0.05, precision=4, step=0.1, **extra,
    )


PROFILE_ITEMS = [
    ("UNIFORM", "Uniform", "An even disk: the ideal thin lens"),
    ("BRIGHT_RIM", "Bright Rim", "Brighter towards the edge of the disk (over-corrected lenses, soap-bubble bokeh)"),
    ("BRIGHT_CENTER", "Bright Center", "Brighter in the middle of the disk (under-corrected lenses): reads softer"),
]


def profile_property(**extra):
    return EnumProperty(name="Bokeh", description="How light spreads over the circle of confusion "
                        "(Bright Rim and Bright Center need the Auto or Exact method)",
                        items=PROFILE_ITEMS, default="UNIFORM", **extra)


def scope_property(**extra):
    return EnumProperty(name="Scope", items=SCOPE_ITEMS, default="BACKGROUND", **extra)


def resolution_property(**extra):
    return IntProperty(
        name="Resolution",
        description="Width of the blurred image: 0 keeps the HDRI's, else its width divided by a power of two",
        default=0, min=0, **extra,
    )


def alpha_from_camera_property(**extra):
    return BoolProperty(
        name="Angle from Camera",
        description="Use the blur angle the scene camera's lens gives the background: "
        "focal length, f-stop and focus distance (or focus object)",
        default=False, **extra,
    )


class CubefiltWorldSettings(bpy.types.PropertyGroup):
    """What the World panel's Blur button asks for."""

    alpha: alpha_property()
    alpha_from_camera: alpha_from_camera_property()
    profile: profile_property()
    method: method_property()
    tolerance: tolerance_property()
    scope: scope_property()
    resolution: resolution_property()


def register() -> None:
    bpy.utils.register_class(CubefiltWorldSettings)
    bpy.types.World.cubefilt = PointerProperty(type=CubefiltWorldSettings)


def unregister() -> None:
    del bpy.types.World.cubefilt
    bpy.utils.unregister_class(CubefiltWorldSettings)
