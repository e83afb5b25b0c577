"""The blur settings, each declared once: the World panel's (`world.cubefilt`) and the Blur operator's.

Blender gathers the `bpy.props` annotations of a class's plain mixin bases, so
each setting is one annotation on one mixin here:

- `BlurSettings`: the settings both take as they are (From Camera, Bokeh,
  Method, Scope);
- `WorldBlurSettings`: the panel's artist-facing forms (an angle with its °,
  Accuracy and Resolution by name), on `CubefiltWorldSettings`;
- `BlurOperatorSettings`: the operator's script forms (also the degrees as a
  number, a tolerance, a width), on ``WORLD_OT_cubefilt_blur``, so
  ``bpy.ops.world.cubefilt_blur(alpha=15, method="EXACT")`` keeps working.

A new setting both share is one line in `BlurSettings` (and its use in
`cubefilt_core.service.request.prepare_request` and the panel's layout); the panel
hands it to the operator by name (`CubefiltWorldSettings.operator_values`).
"""

from __future__ import annotations

import math

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from cubefilt_core.service.request import ACCURACY_TOLERANCES, METHODS, SCOPES, resolution_widths

#: The panel's first blur angle: a 50 mm f/1.4 lens focused at 0.5 m gives 4.1° (see docs/lens.md); in the
#: example scene it reads as a lens's blur (15° washes the forest out, the scene camera's own 0.12° shows nothing).
DEFAULT_ANGLE_DEG = 4.0

METHOD_ITEMS = [
    ("AUTO", "Auto", "Exact blur at the lowest resolution that meets the Accuracy, checked against the exact "
                     "blur of the original"),
    ("EXACT", "Exact", "Exact blur at full resolution (on the HDRI's own grid)"),
    ("ANGULAR", "Angular Extent", "CubeMapGen's filter through a cube (the paper's ФУМ): slow, for comparison"),
    ("BLOCK", "Block", "The paper's adaptive block method (БМ) through a cube: slow, for comparison"),
    ("IMITATION", "Imitation", "The paper's fast approximation (ИР) through a cube: visibly not a true disk"),
]
assert tuple(item[0] for item in METHOD_ITEMS) == METHODS

SCOPE_ITEMS = [
    ("BACKGROUND", "Background", "The camera sees the blurred sky; lighting and reflections keep the sharp one "
                                 "(what a lens does)"),
    ("ALL", "All", "Blur the world texture itself: the lighting and reflections too"),
]
assert tuple(item[0] for item in SCOPE_ITEMS) == SCOPES

ACCURACY_ITEMS = [
    ("DRAFT", "Draft", "About 2 % from the exact blur: fastest"),
    ("FINAL", "Final", "About 0.5 % from the exact blur (no visible difference)"),
    ("FINE", "Fine", "About 0.1 % from the exact blur: slower"),
]
assert {item[0] for item in ACCURACY_ITEMS} == set(ACCURACY_TOLERANCES)

LENS_ITEMS = [
    ("STATIC", "Static", "One blur for the whole shot: the angle set here, or the camera's at the current frame"),
    ("ANIMATED", "Animated", "Every frame gets the blur of its own lens (focus pulls, f-stop or zoom changes): "
                             "baked as an image sequence into a cubefilt folder beside the saved .blend, which "
                             "renders anywhere, a render farm included, without the add-on"),
]

PROFILE_ITEMS = [
    ("UNIFORM", "Uniform", "An even disk: the ideal thin lens"),
    ("BRIGHT_RIM", "Bright Rim", "Brighter towards the edge of the disk (over-corrected lenses, soap-bubble bokeh)"),
    ("BRIGHT_CENTER", "Bright Center", "Brighter in the middle of the disk (under-corrected lenses): reads softer"),
]


def source_width(context: bpy.types.Context) -> int | None:
    """Width of the world's original HDRI (from its size, no pixels read), or None when there is none.

    The recorded original while a blur is applied (the node then shows the result, which may be smaller),
    else the image the Environment Texture shows.
    """
    from cubefilt_core.service.record import RecordError

    from .world_nodes import WorldSetupError, find_environment_texture
    from .world_record import load_record

    world = getattr(context, "world", None) or getattr(getattr(context, "scene", None), "world", None)
    try:
        record = load_record(world)
    except RecordError:
        record = None
    original = bpy.data.images.get(record.original) if record is not None else None
    if original is not None:
        return int(original.size[0]) or None
    try:
        node, _ = find_environment_texture(world)
    except (WorldSetupError, AttributeError, TypeError):
        return None
    return int(node.image.size[0]) or None


#: Static items: a PropertyGroup with a dynamic-items EnumProperty makes the bpy 4.2 module crash at exit
#: (tests/test_addon.py), and the widths are shown beside the menu (`resolution_label`).
RESOLUTION_ITEMS = [
    ("ORIGINAL", "Original", "The blurred image is as wide as the HDRI"),
    ("HALF", "Half", "The blurred image is half as wide as the HDRI (a blurred sky shows no fine detail)"),
    ("QUARTER", "Quarter", "The blurred image is a quarter as wide as the HDRI"),
]


#: The blur angle in radians: the panel's ``blur_angle`` and the operator's ``angle`` (one declaration, two names).
ANGLE = FloatProperty(
    name="Blur", subtype="ANGLE",
    description="Angle of the circle of confusion on the sky: how wide a disk each bright point becomes",
    default=math.radians(DEFAULT_ANGLE_DEG), min=math.radians(0.0001), max=math.pi,
    soft_min=math.radians(0.1), soft_max=math.radians(60.0), step=10, precision=2,
    options=set(),  # no keyframe dot: one blur is one image, whatever the frame (Lens Animated follows the camera)
)


class BlurSettings:
    """The settings the World panel and the Blur operator share, under the same names."""

    alpha_from_camera: BoolProperty(
        name="From Camera",
        description="Take the blur from the scene camera's lens: focal length, f-stop and focus distance "
                    "(or focus object)",
        default=False, options=set(),
    )
    profile: EnumProperty(name="Bokeh", description="How light spreads over the circle of confusion (Bright Rim "
                          "and Bright Center need the Auto or Exact method)", items=PROFILE_ITEMS,
                          default="UNIFORM", options=set())
    method: EnumProperty(name="Method", description="How the blur is computed (Auto is exact where it matters "
                         "and fastest)", items=METHOD_ITEMS, default="AUTO", options=set())
    scope: EnumProperty(name="Scope", description="What sees the blurred sky", items=SCOPE_ITEMS,
                        default="BACKGROUND", options=set())
    lens: EnumProperty(name="Lens", description="One blur, or each frame's own from the camera's animated lens",
                       items=LENS_ITEMS, default="STATIC", options=set())
    invalid_as_black: BoolProperty(
        name="Invalid Pixels as Black",
        description="Blur pixels that are not a number (NaN) or infinite as black; off, such an HDRI is refused",
        default=False, options=set(),
    )
    accuracy: EnumProperty(name="Accuracy", description="How close Auto must come to the exact blur; more accurate "
                           "is slower", items=ACCURACY_ITEMS, default="FINAL", options=set())


#: The Resolution choice (the panel's ``resolution``, the operator's ``size``: one declaration, two names).
RESOLUTION = EnumProperty(name="Resolution", description="Size of the blurred image: the HDRI's, or half or a "
                          "quarter of it (a blurred sky shows no fine detail)", items=RESOLUTION_ITEMS,
                          default="ORIGINAL", options=set())


class WorldBlurSettings(BlurSettings):
    """The panel's settings: the shared ones, the angle with its °, Resolution by name."""

    blur_angle: ANGLE
    resolution: RESOLUTION


class BlurOperatorSettings(BlurSettings):
    """The operator's settings: the shared ones (Accuracy by name), Resolution by name as ``size``, and the
    script forms: the angle in degrees, a tolerance and a width, each used where a script sets it."""

    angle: ANGLE
    size: RESOLUTION
    alpha: FloatProperty(
        name="Blur Angle (degrees)",
        description="For scripts: the angle of the circle of confusion in degrees (the panel sets Blur instead)",
        default=DEFAULT_ANGLE_DEG, min=0.0001, max=180.0, soft_min=0.1, soft_max=60.0, precision=2,
    )
    tolerance: FloatProperty(
        name="Tolerance",
        description="For scripts: the largest error Auto accepts, as a fraction (0.005 = 0.5 %); lower is slower. "
                    "Where set, it replaces Accuracy",
        default=ACCURACY_TOLERANCES["FINAL"], min=1e-4, max=0.2, soft_max=0.05, precision=4, step=0.1,
    )
    resolution: IntProperty(
        name="Width",
        description="For scripts: width of the blurred image in pixels; 0 keeps the HDRI's, else its width "
                    "divided by a power of two. Where set, it replaces Resolution",
        default=0, min=0,
    )
    frames: StringProperty(
        name="Frames",
        description="For scripts, with Lens Animated: the frames to bake, as 1-48 or 1-10,20 (empty: the "
                    "scene's frame range)",
        default="",
    )


#: The names `BlurSettings` gives both the panel and the operator.
SHARED_SETTINGS: tuple[str, ...] = tuple(BlurSettings.__annotations__)


class CubefiltWorldSettings(WorldBlurSettings, bpy.types.PropertyGroup):
    """What the World panel's Blur button asks for."""

    def alpha_deg(self) -> float:
        """The blur angle in degrees."""
        return math.degrees(self.blur_angle)

    def tolerance(self) -> float:
        """Auto's tolerance the Accuracy choice means (a relative error)."""
        return ACCURACY_TOLERANCES[self.accuracy]

    def width(self, context: bpy.types.Context) -> int:
        """The output width the Resolution choice means (0: the HDRI's own, also where it cannot be halved)."""
        return choice_width(self.resolution, context)

    def resolution_label(self, context: bpy.types.Context) -> str:
        """The output width for the panel, beside Resolution ("512 px"; "" without an HDRI)."""
        width = self.width(context) or source_width(context)
        return f"{width} px" if width else ""

    def operator_values(self, context: bpy.types.Context) -> dict[str, object]:
        """These settings as the Blur operator's properties (`BlurOperatorSettings`), by name: Accuracy and
        Resolution as choices (so Adjust Last Operation shows them as the panel does), not as numbers."""
        values = {name: getattr(self, name) for name in SHARED_SETTINGS}
        values.update(angle=self.blur_angle, size=self.resolution)
        return values


def choice_width(choice: str, context: bpy.types.Context) -> int:
    """The output width a Resolution choice means for the world's HDRI (0: its own, also where it cannot be
    halved)."""
    if choice == "ORIGINAL":
        return 0
    return resolution_widths(source_width(context) or 0).get(choice, 0)


def register() -> None:
    bpy.utils.register_class(CubefiltWorldSettings)
    bpy.types.World.cubefilt = PointerProperty(type=CubefiltWorldSettings)


def unregister() -> None:
    del bpy.types.World.cubefilt
    bpy.utils.unregister_class(CubefiltWorldSettings)
