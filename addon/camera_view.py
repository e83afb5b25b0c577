"""What the scene camera sees of the world: frame-corner directions over the frame range, visibility.

Feeds `cubefilt_core.region.camera_region`; all geometry decisions are there.
"""

from __future__ import annotations

import math

import bpy
import numpy as np

from cubefilt_core.camera import CAMERA_TYPES, Camera
from cubefilt_core.lens import camera_coc_angle_deg

#: At most this many frames are sampled for an animated camera (evenly over the range).
MAX_SAMPLED_FRAMES = 120


def world_visible_to_camera(scene) -> tuple[bool, str]:
    """Whether camera rays can see the world background, and why not if they cannot."""
    if scene.render.film_transparent:
        return False, "Film > Transparent is on: the camera sees no background."
    if not _camera_ray_visibility(scene.world):
        return False, "the world is hidden from camera rays (World > Settings > Ray Visibility)."
    return True, ""


def _camera_ray_visibility(world) -> bool:
    """World > Settings > Ray Visibility > Camera, read without writing to the world.

    Cycles keeps it in a group of Python-defined properties, `world.cycles_visibility`. Before Blender 5.0
    such a group lives in the world's own ID properties and reading it creates it (an empty
    ``world["cycles_visibility"]`` left behind by a read); a world without it has the default, visible.
    """
    if bpy.app.version < (5, 0, 0) and "cycles_visibility" not in world.keys():
        return True
    visibility = getattr(world, "cycles_visibility", None)
    return bool(getattr(visibility, "camera", True))


def _animated_ids(camera) -> list:
    """The camera, its parents and its data: the IDs whose animation moves what it sees."""
    chain, ids = camera, []
    while chain is not None:
        ids.append(chain)
        chain = chain.parent
    return ids + [camera.data]


def _is_animated(scene, camera) -> bool:
    if any(marker.camera is not None for marker in scene.timeline_markers):
        return True  # markers switch cameras
    return any(i.animation_data is not None or getattr(i, "constraints", None) for i in _animated_ids(camera))


def action_fcurves(action) -> list:
    """An action's F-curves: `action.fcurves` before Blender 4.4, its layers' channel bags since (layered actions)."""
    if action is None:
        return []
    if hasattr(action, "layers"):
        return [fcurve for layer in action.layers for strip in layer.strips
                for bag in getattr(strip, "channelbags", ()) for fcurve in bag.fcurves]
    return list(action.fcurves)


def _key_frames(scene, camera) -> set[int]:
    """Frames where something changes abruptly: keyframes (and the frame before) of every camera the scene
    uses (its own and the markers') with their parents and data, and the marker frames."""
    frames = set()
    for marker in scene.timeline_markers:
        frames.update((marker.frame - 1, marker.frame))
    cameras = {camera.name: camera} | {m.camera.name: m.camera for m in scene.timeline_markers if m.camera}
    for datablock in (i for cam in cameras.values() for i in _animated_ids(cam)):
        action = datablock.animation_data.action if datablock.animation_data else None
        for fcurve in action_fcurves(action):
            for point in fcurve.keyframe_points:
                frame = int(round(point.co[0]))
                frames.update((frame - 1, frame))
    return {f for f in frames if scene.frame_start <= f <= scene.frame_end}


def frame_corners(scene, camera) -> np.ndarray | None:
    """(4, 3) world directions through the frame corners; None for a panoramic camera (all directions)."""
    data = camera.data
    if data.type == "PANO":
        return None
    rotation = camera.matrix_world.to_3x3().normalized()
    if data.type == "ORTHO":  # parallel rays: every pixel sees the view direction
        forward = rotation @ _vector((0.0, 0.0, -1.0))
        return np.repeat(np.array([tuple(forward)]), 4, axis=0)
    return np.array([tuple(rotation @ corner) for corner in data.view_frame(scene=scene)])


def _vector(values):
    from mathutils import Vector

    return Vector(values)


def camera_corner_directions(scene, all_frames: bool = True) -> list[np.ndarray] | None:
    """Frame-corner directions of the scene camera, one (4, 3) array per sampled frame.

    A static camera gives one entry; an animated camera (or parent,
    constraint, or lens animation, or markers switching cameras) is sampled
    over the scene's frame range (`MAX_SAMPLED_FRAMES` evenly, plus every
    keyframe and marker frame and the frame before it) and the current frame
    is restored.
    With ``all_frames=False`` only the current frame (no frame changes: safe
    in a panel's draw). Returns None when a sampled pose sees all directions
    (panoramic camera).
    """
    camera = scene.camera
    if not all_frames or not _is_animated(scene, camera):
        corners = frame_corners(scene, camera)
        return None if corners is None else [corners]
    start, end = scene.frame_start, scene.frame_end
    count = min(MAX_SAMPLED_FRAMES, end - start + 1)
    frames = {int(round(f)) for f in np.linspace(start, end, max(count, 1))}
    frames = sorted(frames | _key_frames(scene, camera))
    current, subframe = scene.frame_current, scene.frame_subframe
    result = []
    try:
        for frame in frames:
            scene.frame_set(frame)
            corners = frame_corners(scene, scene.camera)  # a marker may have switched the camera
            if corners is None:
                return None
            result.append(corners)
    finally:
        scene.frame_set(current, subframe=subframe)
    return result


def focus_distance(scene) -> float:
    """The camera's focus distance in scene units, as Cycles takes it (``blender/camera.cpp``).

    With a focus object: the absolute value of its offset from the camera
    along the camera's view axis, not the straight-line distance; with a
    focus bone (``dof.focus_subtarget`` of an armature), that bone's head;
    otherwise `dof.focus_distance`.
    """
    camera = scene.camera
    dof = camera.data.dof
    target = dof.focus_object
    if target is None:
        return dof.focus_distance
    where = target.matrix_world
    bone_name = getattr(dof, "focus_subtarget", "")
    if bone_name and target.pose is not None and bone_name in target.pose.bones:
        where = where @ target.pose.bones[bone_name].matrix
    offset = where.translation - camera.matrix_world.translation
    forward = camera.matrix_world.to_3x3().normalized() @ _vector((0.0, 0.0, -1.0))
    return abs(offset.dot(forward))


def scene_camera(scene, texture_rotation) -> Camera | None:
    """The scene camera as `cubefilt_core.camera.Camera` in the texture's directions, or None (orthographic).

    `texture_rotation`: the (3, 3) matrix from world to texture directions
    (`world_nodes.texture_rotation`). The render size includes the
    resolution percentage; the focus is `focus_distance`.
    """
    obj = scene.camera
    data = obj.data
    if data.type not in CAMERA_TYPES:
        return None
    render = scene.render
    percent = render.resolution_percentage / 100.0
    rotation = np.asarray(texture_rotation, dtype=np.float64) @ np.array(obj.matrix_world.to_3x3().normalized())
    dof = data.dof
    return Camera(
        rotation, lens_mm=data.lens, sensor_width_mm=data.sensor_width, sensor_height_mm=data.sensor_height,
        sensor_fit=data.sensor_fit, resolution_x=max(1, round(render.resolution_x * percent)),
        resolution_y=max(1, round(render.resolution_y * percent)), pixel_aspect_x=render.pixel_aspect_x,
        pixel_aspect_y=render.pixel_aspect_y, shift_x=data.shift_x, shift_y=data.shift_y,
        focus_distance=focus_distance(scene), fstop=dof.aperture_fstop, blades=dof.aperture_blades,
        blade_rotation_deg=math.degrees(dof.aperture_rotation), ratio=dof.aperture_ratio, type=data.type,
    )


def camera_is_static(scene) -> bool:
    """No animation, constraint or marker moves or switches the scene camera over the frame range."""
    return not _is_animated(scene, scene.camera)


def camera_alpha_deg(scene) -> tuple[float | None, str]:
    """The blur angle (degrees) the scene camera's lens gives the background, or None and why not.

    Reads focal length, f-stop and focus (distance or object) whether or not
    the camera's own depth of field is switched on; `cubefilt_core.lens`
    turns them into alpha the way Cycles renders them (a panoramic camera's
    aperture is the same, focused on a sphere).
    """
    camera = scene.camera
    if camera is None:
        return None, "the scene has no camera."
    data = camera.data
    if data.type not in CAMERA_TYPES:
        return None, (f"the camera is {data.type.lower()}; alpha from a lens needs a perspective or panoramic "
                      "camera.")
    distance = focus_distance(scene)
    if not distance > 0.0:
        return None, "the camera's focus is at the camera: set Focus Distance or a Focus Object in front of it."
    try:
        return camera_coc_angle_deg(data.lens, data.dof.aperture_fstop, distance), ""
    except (TypeError, ValueError) as exc:
        return None, str(exc)


def renderer_dof_deg(scene) -> float:
    """Angular diameter (degrees) of the renderer's own blur of the background: 0 when camera DOF is off."""
    camera = scene.camera
    if camera is None or not camera.data.dof.use_dof:
        return 0.0
    alpha, _ = camera_alpha_deg(scene)
    return 180.0 if alpha is None else alpha
