"""Properties > World > Depth of Field Blur."""

from __future__ import annotations

import bpy
import numpy as np

from cubefilt_core import region as cf_region
from cubefilt_core.service import animation as cf_animation
from cubefilt_core.service import request as cf_request
from cubefilt_core.service.record import BlurRecord, RecordError

from . import camera_view, operators, world_nodes
from .blurring import nothing_to_blur, settings_changed, setup_problem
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


class WORLD_PT_cubefilt(bpy.types.Panel):
    bl_label = "Depth of Field Blur"
    bl_space_type = "PROPERTIES"
    bl_region_type = "WINDOW"
    bl_context = "world"

    @classmethod
    def poll(cls, context):
        return context.world is not None

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        world = context.world
        settings = world.cubefilt
        column = layout.column()
        scene = context.scene
        camera_alpha, why = camera_view.camera_alpha_deg(scene)
        animated = settings.lens == "ANIMATED"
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
        column.prop(settings, "method")
        row = column.row()
        row.active = settings.method == "AUTO"
        row.prop(settings, "accuracy")
        column.row().prop(settings, "scope", expand=True)
        if settings.scope == "BACKGROUND" and scene.camera is None:
            _label(column, context, "No camera: the whole sky is blurred", icon="INFO")
        row = column.row()
        row.prop(settings, "resolution")
        row.label(text=settings.resolution_label(context))
        column.prop(settings, "invalid_as_black")
        problem = setup_problem(context)
        reason = problem or nothing_to_blur(context)
        if reason:
            _label(layout, context, reason[0].upper() + reason[1:], icon="ERROR" if problem else "INFO")
        row = layout.row(align=True)
        op = row.operator(operators.WORLD_OT_cubefilt_blur.bl_idname, text="Blur", icon="SHADING_RENDERED")
        for name, value in settings.operator_values(context).items():
            setattr(op, name, value)
        row.operator(operators.WORLD_OT_cubefilt_revert.bl_idname, text="Revert", icon="LOOP_BACK")
        try:
            record = load_record(world)
        except RecordError as exc:
            _label(layout, context, f"The last blur's record cannot be read: {exc}", icon="ERROR")
            return
        if record is None:
            return
        box = layout.box()
        bokeh = record.profile.replace("_", " ")
        what = "the background" if record.scope == "BACKGROUND" else "the world"
        _label(box, context, f"{record.original}: {what} blurred {cf_request.format_degrees(record.alpha)}"
               + ("" if bokeh == "uniform" else f", {bokeh} bokeh"))
        if record.seconds is not None:
            _label(box, context, record.summary())
        for note in record.notes:
            _label(box, context, note[0].upper() + note[1:], icon="INFO")
        if record.outside_work_size is not None:
            _label(box, context, "The rest of the sky: a quick low-resolution blur, for the viewport", icon="INFO")
        if record.sequence is not None:
            first, last, images = record.sequence
            summary = cf_animation.bake_summary(last - first + 1, images)
            _label(box, context, f"Animated, frames {first}-{last}: {summary}", icon="RENDER_ANIMATION")
        elif camera_outside_region(scene, record):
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


CLASSES = (WORLD_PT_cubefilt,)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
