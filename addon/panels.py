"""Properties > World > Depth of Field Blur."""

from __future__ import annotations

import bpy
import numpy as np

from cubefilt_core import region as cf_region
from cubefilt_core.free_memory import format_bytes
from cubefilt_core.service import request as cf_request
from cubefilt_core.service.record import BlurRecord, RecordError
from cubefilt_core.service.request import ACCURACY_TOLERANCES

from . import camera_view, operators, world_nodes
from .blurring import (
    ESTIMATE_FROM_SECONDS,
    bake_estimate,
    blur_estimate,
    nothing_to_blur,
    settings_changed,
    setup_problem,
)
from .world_record import load_record, record_tree


def camera_outside_region(scene: bpy.types.Scene, record: BlurRecord) -> bool:
    """True when the camera, at the current frame, sees sky outside the region the last blur computed."""
    if record.scope != "BACKGROUND" or not record.region or scene.camera is None:
        return False
    corners = camera_view.camera_corner_directions(scene, all_frames=False)
    if corners is None:
        return True
    world = scene.world
    tree = record_tree(world, record)
    node = tree.nodes.get(record.node) if tree is not None else None
    rotation = world_nodes.texture_rotation(node) if node is not None else None
    if rotation is None:
        return True
    region = cf_region.region_from_list(record.region)
    for frame_corners in corners:
        axis, half = cf_region.frustum_cone(frame_corners)
        axis = np.array(rotation) @ axis
        if not cf_region.region_covers(region, (axis, half)):
            return True
    return False


def _label(layout, context, text: str, icon: str = "NONE") -> None:
    """A label wrapped to the panel's width (a long line is cut with "..." otherwise); the icon on the first line."""
    import textwrap

    region = getattr(context, "region", None)
    scale = (context.preferences.system.ui_scale if getattr(context, "preferences", None) else 0.0) or 1.0
    width = region.width if region is not None else 300
    lines = textwrap.wrap(text, max(20, int((width - 50) / (6.5 * scale)))) or [""]
    column = layout.column(align=True)
    for n, line in enumerate(lines):
        column.label(text=line, icon=icon if n == 0 else "BLANK1")


def _length(scene, value: float) -> str:
    """A distance in scene units, with the scene's unit ("6.09 m", "20 ft")."""
    units = scene.unit_settings
    if units.system == "NONE":
        return f"{value:.3g}"
    return bpy.utils.units.to_string(units.system, "LENGTH", value * units.scale_length, precision=3)


class WorldPanel:
    """Where the panels are: Properties › World, for a world."""

    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "world"

    @classmethod
    def poll(cls, context):
        return context.world is not None


class WORLD_PT_cubefilt(WorldPanel, bpy.types.Panel):
    """Blur and Revert first (in sight however long the panel), then the settings, then what the last blur did."""

    bl_label = "Depth of Field Blur"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        world = context.world
        settings = world.cubefilt
        scene = context.scene
        row = layout.row(align=True)
        row.scale_y = 1.4
        op = row.operator(operators.WORLD_OT_cubefilt_blur.bl_idname, text="Blur", icon="SHADING_RENDERED")
        for name, value in settings.operator_values(context).items():
            setattr(op, name, value)
        row.operator(operators.WORLD_OT_cubefilt_revert.bl_idname, text="Revert", icon="LOOP_BACK")
        problem = setup_problem(context)
        reason = problem or nothing_to_blur(context)
        if reason:
            _label(layout, context, reason[0].upper() + reason[1:], icon="ERROR" if problem else "INFO")
        else:
            draw_estimate(layout, context)
        camera_alpha, why = camera_view.camera_alpha_deg(scene)
        animated = settings.lens == "ANIMATED"
        column = layout.column()
        column.row().prop(settings, "lens", expand=True)  # side by side, as Blender's own
        row = column.row()
        row.active = not settings.alpha_from_camera and not animated
        row.prop(settings, "blur_angle")
        if animated:
            _label(column, context, f"Frames {scene.frame_start}-{scene.frame_end}: each frame's own lens, baked "
                   "as an image sequence", icon="RENDER_ANIMATION")
        else:
            column.prop(settings, "alpha_from_camera")
        if settings.alpha_from_camera and not animated:
            if camera_alpha is None:
                _label(column, context, f"No angle: {why}", icon="ERROR")
            else:
                data = scene.camera.data
                _label(column, context, f"{data.lens:g} mm f/{data.dof.aperture_fstop:g} at "
                       f"{_length(scene, camera_view.focus_distance(scene))}: "
                       f"{cf_request.format_degrees(camera_alpha)}", icon="CAMERA_DATA")
        column.prop(settings, "profile")
        column.row().prop(settings, "scope", expand=True)
        if settings.scope == "BACKGROUND" and scene.camera is None:
            _label(column, context, "No camera: the whole sky is blurred", icon="INFO")
        row = column.row()
        row.prop(settings, "resolution")
        row.label(text=settings.resolution_label(context))
        column.prop(settings, "invalid_as_black")
        try:
            record = load_record(world)
        except RecordError as exc:
            _label(layout, context, f"The last blur's record cannot be read: {exc}", icon="ERROR")
            return
        if record is not None:
            draw_record(layout, context, record, camera_alpha)


def draw_estimate(layout, context) -> None:
    """Before the click, for a blur long enough to wait for: its time and memory, and what Half would take
    (with the error it would add) where that stays within Draft's accuracy."""
    if context.world.cubefilt.lens == "ANIMATED":
        bake = bake_estimate(context)
        if bake is not None and bake.seconds >= ESTIMATE_FROM_SECONDS:
            images = f"{'up to ' if bake.upper_bound else ''}{bake.images} image{'s' if bake.images > 1 else ''}"
            _label(layout, context, f"This bake: {images}, about {_seconds(bake.seconds)} and "
                   f"{format_bytes(bake.disk_bytes)} on disk.", icon="TIME")
        return
    found = blur_estimate(context)
    if found is None or found[0].seconds < ESTIMATE_FROM_SECONDS:
        return
    estimate, half_error = found
    what = "up to " if estimate.upper_bound else ""
    text = f"This blur: {what}about {_seconds(estimate.seconds)} and {format_bytes(estimate.peak_bytes)} of memory"
    if context.world.cubefilt.resolution == "ORIGINAL" and half_error <= ACCURACY_TOLERANCES["DRAFT"]:
        half = blur_estimate(context, "HALF")
        if half is not None:
            text += (f". Resolution Half: {what}about {_seconds(half[0].seconds)}, within about "
                     f"{100 * half_error:.1g} % of it")
    _label(layout, context, text + ".", icon="TIME")


def _seconds(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 90 else f"{seconds / 60:.1f} min"


def draw_record(layout, context, record: BlurRecord, camera_alpha: float | None) -> None:
    """The box under the settings: what the shown result is, and whether it is still what they ask for."""
    scene, settings = context.scene, context.world.cubefilt
    box = layout.box()
    _label(box, context, record.headline(), icon="RENDER_ANIMATION" if record.sequence is not None else "NONE")
    if record.seconds is not None and record.sequence is None:
        _label(box, context, record.summary())
    for note in record.notes:
        _label(box, context, note[0].upper() + note[1:], icon="INFO")
    if record.outside_work_size is not None:
        _label(box, context, "The rest of the sky: a quick low-resolution blur, for the viewport", icon="INFO")
    if record.sequence is None and camera_outside_region(scene, record):
        _label(box, context, "The camera now sees sky the blur did not compute: Blur again", icon="ERROR")
    if (settings.alpha_from_camera and record.sequence is None and camera_alpha is not None
            and abs(camera_alpha - record.alpha) > 0.005):
        _label(box, context, f"The camera's lens now gives {cf_request.format_degrees(camera_alpha)}: Blur again",
               icon="ERROR")
    changed = settings_changed(context, record)
    if changed:
        _label(box, context, f"Changed since this blur: {', '.join(changed)}. Blur again to see it.",
               icon="ERROR")
    if scene.camera is not None and scene.camera.data.dof.use_dof:
        _label(box, context, "Camera DOF is on: the renderer blurs this blurred sky again.", icon="ERROR")
        row = box.row(align=True)
        setup = operators.WORLD_OT_cubefilt_dof_setup.bl_idname
        row.operator(setup, text="Prefiltered").mode = "PREFILTERED"
        row.operator(setup, text="Renderer DOF").mode = "RENDERER"


class WORLD_PT_cubefilt_advanced(WorldPanel, bpy.types.Panel):
    """Closed at first: the method (Auto unless comparing the paper's) and Auto's accuracy."""

    bl_label = "Advanced"
    bl_parent_id = "WORLD_PT_cubefilt"
    bl_options = {"DEFAULT_CLOSED"}

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        settings = context.world.cubefilt
        layout.prop(settings, "method")
        row = layout.row()
        row.active = settings.method == "AUTO"
        row.prop(settings, "accuracy")


CLASSES = (WORLD_PT_cubefilt, WORLD_PT_cubefilt_advanced)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
