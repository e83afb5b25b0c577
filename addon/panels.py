"""Properties > World > Depth of Field Blur."""

from __future__ import annotations

import bpy
import numpy as np

from cubefilt_core import region as cf_region

from . import camera_view, operators, world_nodes


def camera_outside_region(scene, record: dict) -> bool:
    """True when the camera, at the current frame, sees sky outside the region the last blur computed."""
    if record.get("scope") != "BACKGROUND" or not record.get("region") or scene.camera is None:
        return False
    corners = camera_view.camera_corner_directions(scene, all_frames=False)
    if corners is None:
        return True
    world = scene.world
    tree = operators._record_tree(world, record)
    node = tree.nodes.get(record["node"]) if tree is not None else None
    rotation = world_nodes.texture_rotation(node) if node is not None else None
    if rotation is None:
        return True
    region = cf_region.region_from_list(record["region"])
    for frame_corners in corners:
        axis, half = cf_region.frustum_cone(frame_corners)
        axis = np.array(rotation) @ axis
        if not cf_region.region_covers(region, (axis, half)):
            return True
    return False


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
        row = column.row()
        row.active = not settings.alpha_from_camera
        row.prop(settings, "alpha")
        column.prop(settings, "alpha_from_camera")
        if settings.alpha_from_camera:
            if camera_alpha is None:
                column.label(text=f"No angle: {why}", icon="ERROR")
            else:
                data = scene.camera.data
                column.label(text=f"{data.lens:g} mm f/{data.dof.aperture_fstop:g} focused at "
                                  f"{camera_view.focus_distance(scene):.3g}: {camera_alpha:.2f}°", icon="CAMERA_DATA")
        column.prop(settings, "profile")
        column.prop(settings, "method")
        row = column.row()
        row.active = settings.method == "AUTO"
        row.prop(settings, "tolerance")
        column.prop(settings, "scope", expand=True)
        column.prop(settings, "resolution")
        row = layout.row(align=True)
        op = row.operator(operators.WORLD_OT_cubefilt_blur.bl_idname, icon="SHADING_RENDERED")
        op.alpha, op.alpha_from_camera = settings.alpha, settings.alpha_from_camera
        op.method, op.tolerance, op.profile = settings.method, settings.tolerance, settings.profile
        op.scope, op.resolution = settings.scope, settings.resolution
        row.operator(operators.WORLD_OT_cubefilt_revert.bl_idname, icon="LOOP_BACK")
        record = operators.load_record(world)
        if record is None:
            return
        box = layout.box()
        bokeh = record.get("profile", "uniform").replace("_", " ")
        box.label(text=f"Last: {record['original']} blurred {record['alpha']:g}°, {bokeh} ({record['scope'].title()})")
        if "seconds" in record:
            work = record.get("work_size", "?")
            at = f"{work} x {work // 2} px" if record.get("grid") == "equirect" and isinstance(work, int) else f"face size {work}"
            box.label(text=f"{record.get('method', '')} at {at}, {record['seconds']:.1f} s, width {record.get('width', '?')}")
        if record.get("measured_error") is not None:
            box.label(text=f"Measured error {record['measured_error']:.2%}")
        if record.get("computed_fraction", 1.0) < 1.0:
            box.label(text=f"Computed {record['computed_fraction']:.0%} of the sky (what the camera sees)")
        for note in record.get("notes", []):
            box.label(text=note, icon="INFO")
        if camera_outside_region(scene, record):
            box.label(text="The camera now sees sky the blur did not compute: Blur again", icon="ERROR")
        if settings.alpha_from_camera and camera_alpha is not None and abs(camera_alpha - record["alpha"]) > 0.005:
            box.label(text=f"The camera's lens now gives {camera_alpha:.2f}°: Blur again", icon="ERROR")
        if scene.camera is not None and scene.camera.data.dof.use_dof:
            box.label(text="Camera DOF is on: the renderer blurs this blurred sky again.", icon="ERROR")
            row = box.row(align=True)
            row.operator(operators.WORLD_OT_cubefilt_dof_setup.bl_idname, text="Prefiltered, DOF Off").mode = "PREFILTERED"
            row.operator(operators.WORLD_OT_cubefilt_dof_setup.bl_idname, text="Renderer DOF Only").mode = "RENDERER"


CLASSES = (WORLD_PT_cubefilt,)

register, unregister = bpy.utils.register_classes_factory(CLASSES)
