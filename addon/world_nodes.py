"""The world's shader nodes: find the Environment Texture, wire the blurred image in, undo it exactly.

What was changed is a `cubefilt_core.service.record.NodeWiring`, kept in the world's
`BlurRecord` (`world_record`), so `revert` needs nothing but the record and
the node tree.
"""

from __future__ import annotations

import bpy

from cubefilt_core.errors import CubefiltError
from cubefilt_core.service.record import BlurRecord, LinkTarget, NodeWiring

from .camera_view import action_fcurves

#: Names of the nodes the BACKGROUND scope adds (Blender may append .001).
BLURRED_NODE = "cubefilt blurred background"
LIGHT_PATH_NODE = "cubefilt light path"
MIX_NODE = "cubefilt camera mix"
PLATE_NODE = "cubefilt camera plate"
#: What the node editor and Surface > Color show for them (the names above are for finding them again).
NODE_LABELS = {BLURRED_NODE: "Blurred Background", LIGHT_PATH_NODE: "Light Path", MIX_NODE: "Blurred for Camera",
               PLATE_NODE: "Camera's Own Lens"}
#: ID property on a camera plate image: its geometry (`cubefilt_core.window_grid.WindowPlate.window`, 13 floats).
PLATE_WINDOW = "cubefilt_plate_window"
#: ID property on an animated bake's plate sequence: each frame's geometry, {"<frame>": 13 floats}, or [0.0] for a
#: frame that reads no plate (blurred within a pixel, or by the round cap).
PLATE_WINDOWS = "cubefilt_plate_windows"
#: The facing threshold of a frame that reads no plate: no direction's d.forward passes it.
_NO_PLATE = 1e30
#: Custom property on the nodes cubefilt changed ("source") or added ("added"), so renaming them loses nothing.
ROLE = "cubefilt_role"


class WorldSetupError(CubefiltError):
    """The world cannot be blurred as it is; the message says why and what to do."""


def _linked_from(socket):
    """(node, output socket) feeding an input socket, skipping muted links; None if unlinked."""
    for link in socket.links:
        if getattr(link, "is_muted", False) or not link.is_valid:
            continue
        return link.from_node, link.from_socket
    return None


def _active_output(tree, kind: str):
    outputs = [n for n in tree.nodes if n.type == kind]
    for node in outputs:
        if getattr(node, "is_active_output", False):
            return node
    return outputs[0] if outputs else None


def find_environment_texture(world):
    """The Environment Texture node that feeds the world's active output.

    Walks upstream from the active World Output's Surface input, through
    reroutes, shaders and node groups (into a group through its Group Output,
    back out through its Group Input).

    Returns
    -------
    (node, tree): the ShaderNodeTexEnvironment and the node tree holding it
    (the world's tree or a node group's).

    Raises
    ------
    WorldSetupError
        No world, no nodes, no output, no Environment Texture, no image on it,
        or a projection other than equirectangular.
    """
    if world is None:
        raise WorldSetupError("the scene has no world: add one in Properties > World, with an Environment Texture.")
    tree = world.node_tree
    if tree is None or (bpy.app.version < (5, 0, 0) and not world.use_nodes):
        raise WorldSetupError(
            f"world {world.name!r} does not use shader nodes: click Use Nodes in Properties > World "
            "and connect an Environment Texture to the Background."
        )
    output = _active_output(tree, "OUTPUT_WORLD")
    if output is None:
        raise WorldSetupError(f"world {world.name!r} has no World Output node.")
    # depth-first from the Surface input; groups entered through their outputs
    start = output.inputs.get("Surface") or output.inputs[0]
    stack = [(tree, start, ())]
    seen = set()
    found = []
    while stack:
        current_tree, socket, groups = stack.pop()
        source = _linked_from(socket)
        if source is None:
            continue
        node, out_socket = source
        key = (current_tree.name, node.name, groups)
        if key in seen:
            continue
        seen.add(key)
        if node.bl_idname == "ShaderNodeTexEnvironment":
            found.append((node, current_tree))
            continue
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
            group_out = _active_output(node.node_tree, "GROUP_OUTPUT")
            if group_out is not None:
                index = list(node.outputs).index(out_socket)
                if index < len(group_out.inputs):
                    stack.append((node.node_tree, group_out.inputs[index], groups + ((current_tree, node),)))
            continue
        if node.type == "GROUP_INPUT" and groups:
            outer_tree, group_node = groups[-1]
            index = list(node.outputs).index(out_socket)
            if index < len(group_node.inputs):
                stack.append((outer_tree, group_node.inputs[index], groups[:-1]))
            continue
        for inp in reversed(list(node.inputs)):
            if inp.enabled:
                stack.append((current_tree, inp, groups))
    if not found:
        raise WorldSetupError(
            f"world {world.name!r} has no Environment Texture connected to its output: "
            "add one (Shift A > Texture > Environment Texture) and connect it to the Background's Color."
        )
    node, node_tree = found[0]
    if node.image is None:
        raise WorldSetupError(f"the Environment Texture {node.name!r} has no image: open an HDRI in it.")
    if node.projection != "EQUIRECTANGULAR":
        raise WorldSetupError(
            f"the Environment Texture {node.name!r} uses {node.projection.replace('_', ' ').lower()} projection; "
            "cubefilt blurs equirectangular images only (convert the mirror ball to an equirect first)."
        )
    return node, node_tree


def _is_generated(source) -> bool:
    """Whether (node, socket) is Texture Coordinate > Generated, the world's view direction."""
    return source is not None and source[0].bl_idname == "ShaderNodeTexCoord" and source[1].name == "Generated"


def _identity_texture_mapping(mapping) -> bool:
    """Whether a node's own Texture Mapping panel (Cycles applies it) leaves directions alone."""
    return (
        not any(mapping.translation) and not any(mapping.rotation) and tuple(mapping.scale) == (1.0, 1.0, 1.0)
        and (mapping.mapping_x, mapping.mapping_y, mapping.mapping_z) == ("X", "Y", "Z")
        and not mapping.use_min and not mapping.use_max
    )


def texture_rotation(env_node):
    """The 3x3 matrix taking world directions to the texture's lookup directions, or None if unknown.

    Identity when the Vector input is unlinked or is Texture Coordinate
    Generated (or a muted Mapping node on it); for a Mapping node of type
    Point or Vector on Generated, with unlinked Rotation and Scale, a uniform
    scale and zero Location, its rotation (the lookup normalises the
    direction). The node's own Texture Mapping must be the identity.
    Anything else: None, and the caller computes the whole sphere.
    """
    from mathutils import Euler, Matrix

    if not _identity_texture_mapping(env_node.texture_mapping):
        return None
    source = _linked_from(env_node.inputs["Vector"])
    if source is None or _is_generated(source):
        return Matrix.Identity(3)
    node, _ = source
    if node.bl_idname != "ShaderNodeMapping":
        return None
    inputs = node.inputs
    if not _is_generated(_linked_from(inputs["Vector"])):
        return None
    if node.mute:  # a muted node passes its vector through
        return Matrix.Identity(3)
    if node.vector_type not in {"POINT", "VECTOR"} or inputs["Rotation"].is_linked or inputs["Scale"].is_linked:
        return None
    scale = tuple(inputs["Scale"].default_value)
    if not (scale[0] > 0 and abs(scale[1] - scale[0]) < 1e-9 * scale[0] and abs(scale[2] - scale[0]) < 1e-9 * scale[0]):
        return None  # a non-uniform scale does not map cones to cones
    location = inputs.get("Location")
    if node.vector_type == "POINT" and location is not None and (location.is_linked or any(location.default_value)):
        return None
    return Euler(inputs["Rotation"].default_value).to_matrix()


def _copy_rna(source, target) -> None:
    """Copy every writable, non-pointer property of one RNA struct onto another of the same type."""
    for prop in source.bl_rna.properties:
        if prop.is_readonly or prop.identifier == "rna_type" or prop.type in {"POINTER", "COLLECTION"}:
            continue
        try:
            setattr(target, prop.identifier, getattr(source, prop.identifier))
        except (AttributeError, TypeError, ValueError):
            pass


def _tag(node, role: str) -> None:
    node[ROLE] = role


def recorded_source_node(tree, record: BlurRecord):
    """The Environment Texture a record changed: by its recorded name, else by its tag (the user renamed it)."""
    node = tree.nodes.get(record.node)
    if node is not None and node.get(ROLE) == "source":
        return node
    return next((n for n in tree.nodes if n.get(ROLE) == "source"), node)


def _added_nodes(tree, record: BlurRecord) -> list:
    named = [tree.nodes.get(name) for name in record.added]
    tagged = [n for n in tree.nodes if n.get(ROLE) == "added"]
    return list({n.name: n for n in named + tagged if n is not None}.values())


def wire(scope: str, tree, env_node, source_image, blurred_image, plate_image=None) -> NodeWiring:
    """`wire_all` for scope "ALL", else `wire_background` (with the camera's plate, if any)."""
    if scope == "ALL":
        return wire_all(env_node, source_image, blurred_image)
    return wire_background(tree, env_node, source_image, blurred_image, plate_image)


def wire_all(env_node, source_image, blurred_image) -> NodeWiring:
    """Scope ALL: the Environment Texture shows the blurred image. Returns what changed."""
    wiring = NodeWiring(scope="ALL", node=env_node.name, original=source_image.name)
    env_node.image = blurred_image
    _tag(env_node, "source")
    return wiring


def wire_background(tree, env_node, source_image, blurred_image, plate_image=None) -> NodeWiring:
    """Scope BACKGROUND: camera rays see the blurred image, all other rays the original.

    Adds a copy of the Environment Texture (same projection, interpolation,
    texture and colour mapping, vector input) with the blurred image, a Light
    Path node and a Mix (Color) with Factor = Is Camera Ray, A = original,
    B = blurred, and moves the original Color's links (muted or not) onto the
    mix. With `plate_image` (a camera plate, `storage.PLATE_WINDOW` on it),
    the blurred copy's colour passes through `_plate_lookup` first: the plate
    where it covers the direction, the blurred equirect elsewhere. Returns
    what changed.
    """
    color = env_node.outputs["Color"]
    targets = tuple(LinkTarget(link.to_node.name, link.to_socket.identifier, bool(getattr(link, "is_muted", False)))
                    for link in color.links)
    nodes, links = tree.nodes, tree.links
    blurred = nodes.new("ShaderNodeTexEnvironment")
    blurred.name, blurred.label = BLURRED_NODE, NODE_LABELS[BLURRED_NODE]
    blurred.image = blurred_image
    for attr in ("projection", "interpolation"):
        setattr(blurred, attr, getattr(env_node, attr))
    for attr in ("texture_mapping", "color_mapping"):
        _copy_rna(getattr(env_node, attr), getattr(blurred, attr))
    blurred.location = (env_node.location.x, env_node.location.y - 320)
    vector = _linked_from(env_node.inputs["Vector"])
    if vector is not None:
        links.new(vector[1], blurred.inputs["Vector"])
    light_path = nodes.new("ShaderNodeLightPath")
    light_path.name, light_path.label = LIGHT_PATH_NODE, NODE_LABELS[LIGHT_PATH_NODE]
    highest = max([env_node.location.y] + [tree.nodes[t.node].location.y for t in targets])
    light_path.location = (env_node.location.x, highest + 420)  # above the nodes it feeds, not over them
    mix = nodes.new("ShaderNodeMix")
    mix.name, mix.label = MIX_NODE, NODE_LABELS[MIX_NODE]
    mix.data_type = "RGBA"
    mix.blend_type = "MIX"
    mix.clamp_factor = True
    # beside the blurred copy, below the nodes it feeds: on top of the Background node it would hide it
    lowest = min([env_node.location.y] + [tree.nodes[t.node].location.y for t in targets])
    mix.location = (env_node.location.x + 320, lowest - 320)
    by_id = {s.identifier: s for s in mix.inputs}
    links.new(light_path.outputs["Is Camera Ray"], by_id["Factor_Float"])
    links.new(color, by_id["A_Color"])
    plate_nodes = []
    if plate_image is None:
        links.new(blurred.outputs["Color"], by_id["B_Color"])
    else:
        camera_color, plate_nodes = _plate_lookup(tree, vector, blurred, plate_image)
        links.new(camera_color, by_id["B_Color"])
    result = next(s for s in mix.outputs if s.identifier == "Result_Color")
    for node_name, socket_id, muted in targets:
        target = next(s for s in tree.nodes[node_name].inputs if s.identifier == socket_id)
        link = links.new(result, target)
        if muted:
            link.is_muted = True
    for node in (blurred, light_path, mix, *plate_nodes):
        _tag(node, "added")
    _tag(env_node, "source")
    return NodeWiring(scope="BACKGROUND", node=env_node.name, original=source_image.name,
                      added=(blurred.name, light_path.name, mix.name, *(n.name for n in plate_nodes)),
                      targets=targets)


def _plate_lookup(tree, vector, blurred, plate_image) -> tuple:
    """Nodes that read the camera plate by the direction's window-plane point: (colour output, the nodes added).

    The direction d is what the Environment Texture looks up (its Vector
    input, else Generated: the ray direction). With the plate's geometry
    (`cubefilt_core.window_grid.WindowPlate.window`: bounds, right, up,
    forward) x = d.right / d.forward and y = d.up / d.forward map to
    u = (x - x_min) / (x_max - x_min), v = (y - y_min) / (y_max - y_min); an
    Image Texture (Linear, Clip) reads the plate there, and a Mix takes it
    where its alpha is 1 and d.forward > 0, the blurred equirect elsewhere.
    An animated bake's plate sequence (`PLATE_WINDOWS` on it) gets that
    geometry keyframed frame by frame (`_animate_geometry`) and plays frame
    f's plate on frame f.
    """
    window = [float(v) for v in plate_image[PLATE_WINDOW]]
    nodes, links = tree.nodes, tree.links
    added = []
    base_x, base_y = blurred.location.x - 900, blurred.location.y - 360

    def place(node, column: int, row: int):
        node.location = (base_x + 180 * column, base_y - 160 * row)
        added.append(node)
        return node

    if vector is None:
        coord = place(nodes.new("ShaderNodeTexCoord"), 0, 0)
        vector = (coord, coord.outputs["Generated"])

    def dot(row: int):
        node = place(nodes.new("ShaderNodeVectorMath"), 1, row)
        node.operation = "DOT_PRODUCT"
        links.new(vector[1], node.inputs[0])
        return node.outputs["Value"]

    def math(operation: str, column: int, row: int, *inputs):
        node = place(nodes.new("ShaderNodeMath"), column, row)
        node.operation = operation
        for socket, value in zip(node.inputs, inputs):
            if isinstance(value, float):
                socket.default_value = value
            else:
                links.new(value, socket)
        return node.outputs[0]

    x, y, z = dot(0), dot(1), dot(2)
    u = math("MULTIPLY_ADD", 3, 0, math("DIVIDE", 2, 0, x, z), 1.0, 0.0)
    v = math("MULTIPLY_ADD", 3, 1, math("DIVIDE", 2, 1, y, z), 1.0, 0.0)
    facing = math("GREATER_THAN", 3, 2, z, 0.0)
    combine = place(nodes.new("ShaderNodeCombineXYZ"), 4, 0)
    links.new(u, combine.inputs[0])
    links.new(v, combine.inputs[1])
    texture = place(nodes.new("ShaderNodeTexImage"), 5, 0)
    texture.name, texture.label = PLATE_NODE, NODE_LABELS[PLATE_NODE]
    texture.image, texture.interpolation, texture.extension = plate_image, "Linear", "CLIP"
    links.new(combine.outputs[0], texture.inputs["Vector"])
    inside = math("MULTIPLY", 4, 2, texture.outputs["Alpha"], facing)
    geometry = [x.node.inputs[1], y.node.inputs[1], z.node.inputs[1], u.node.inputs[1], u.node.inputs[2],
                v.node.inputs[1], v.node.inputs[2], facing.node.inputs[1]]
    for socket, value in zip(geometry, _geometry_values(window)):
        socket.default_value = value
    windows = plate_image.get(PLATE_WINDOWS)
    if windows is not None:
        _animate_geometry(tree, geometry, {int(f): [float(v) for v in w] for f, w in windows.items()})
        first, last = min(int(f) for f in windows.keys()), max(int(f) for f in windows.keys())
        # image number = clamp(frame - first + 1, 0, count) + first - 1: frame f plays the plate of frame f
        set_image_user(texture, first, last - first + 1, first - 1, True)
    mix = place(nodes.new("ShaderNodeMix"), 6, 0)
    mix.data_type, mix.blend_type, mix.clamp_factor = "RGBA", "MIX", True
    by_id = {s.identifier: s for s in mix.inputs}
    links.new(inside, by_id["Factor_Float"])
    links.new(blurred.outputs["Color"], by_id["A_Color"])
    links.new(texture.outputs["Color"], by_id["B_Color"])
    return next(s for s in mix.outputs if s.identifier == "Result_Color"), added


def _geometry_values(window: list[float], shown: bool = True) -> list:
    """The plate lookup's socket values for a plate's geometry (`_plate_lookup`'s `geometry` sockets, in order):
    the axes, u and v's scale and offset, and the facing threshold (`_NO_PLATE` where the plate is not read)."""
    x0, x1, y0, y1 = window[:4]
    return [window[4:7], window[7:10], window[10:13], 1.0 / (x1 - x0), -x0 / (x1 - x0), 1.0 / (y1 - y0),
            -y0 / (y1 - y0), 0.0 if shown else _NO_PLATE]


def _animate_geometry(tree, geometry: list, windows: dict[int, list[float]]) -> None:
    """Keyframe the plate lookup's sockets with each frame's geometry (constant interpolation): an animated
    bake's plate sequence plays one plate per frame, each read with its own camera's axes and bounds.

    A frame without a plate (`[0.0]`) keeps the geometry before it and turns the lookup off. Keys only where
    a value changes; before the first and after the last frame, the first and last frame's values hold."""
    frames = sorted(windows)
    shown = [windows[f] for f in frames if len(windows[f]) == 13]
    if not shown:
        return
    had_action = tree.animation_data is not None and tree.animation_data.action is not None
    current, keyed = shown[0], [None] * len(geometry)
    for frame in frames:
        if len(windows[frame]) == 13:
            current = windows[frame]
        for index, (socket, value) in enumerate(zip(geometry, _geometry_values(current, len(windows[frame]) == 13))):
            if keyed[index] != value:
                socket.default_value = keyed[index] = value
                socket.keyframe_insert("default_value", frame=frame)
    for fcurve in _node_fcurves(tree, {socket.node.name for socket in geometry}):
        for point in fcurve.keyframe_points:
            point.interpolation = "CONSTANT"
    if not had_action:  # made for the plate: `_remove_node_animation` removes it with the plate's nodes
        tree.animation_data.action[ROLE] = "added"


def _node_fcurves(tree, names: set[str]) -> list:
    """The F-curves of `tree`'s action that animate the nodes named `names`."""
    action = tree.animation_data.action if tree.animation_data else None
    prefixes = tuple(f'nodes["{bpy.utils.escape_identifier(name)}"]' for name in names)
    return [fcurve for fcurve in action_fcurves(action) if fcurve.data_path.startswith(prefixes)]


def _remove_node_animation(tree, names: set[str]) -> None:
    """Remove the F-curves animating the nodes named `names` (Blender 5 drops a removed node's own; earlier
    versions leave them); an action cubefilt made and left empty goes too, and the tree's animation data
    with it unless it holds the artist's drivers or NLA tracks."""
    data = tree.animation_data
    action = data.action if data else None
    if action is None:
        return
    doomed = _node_fcurves(tree, names)
    if hasattr(action, "layers"):
        for layer in action.layers:
            for strip in layer.strips:
                for bag in getattr(strip, "channelbags", ()):
                    for fcurve in [f for f in bag.fcurves if f in doomed]:
                        bag.fcurves.remove(fcurve)
    else:
        for fcurve in doomed:
            action.fcurves.remove(fcurve)
    if action.get(ROLE) == "added" and not action_fcurves(action):
        data.action = None
        if action.users == 0:
            bpy.data.actions.remove(action)
        if not data.drivers and not data.nla_tracks:
            tree.animation_data_clear()


def image_user_settings(node) -> tuple[int, int, int, bool]:
    """A texture node's image-user playback settings: (frame_start, frame_duration, frame_offset, auto_refresh)."""
    user = node.image_user
    return int(user.frame_start), int(user.frame_duration), int(user.frame_offset), bool(user.use_auto_refresh)


def set_image_user(node, frame_start: int, frame_duration: int, frame_offset: int, auto_refresh: bool) -> None:
    """Set a texture node's image-user playback settings (the inverse of `image_user_settings`)."""
    user = node.image_user
    user.frame_start, user.frame_duration, user.frame_offset = frame_start, frame_duration, frame_offset
    user.use_auto_refresh = auto_refresh


def result_node(tree, record: BlurRecord):
    """The node that shows the blurred image: the Environment Texture (ALL) or the added copy (BACKGROUND)."""
    if record.scope == "ALL":
        return recorded_source_node(tree, record)
    return tree.nodes.get(record.added[0]) if record.added else None


def record_is_current(tree, record: BlurRecord) -> bool:
    """Whether the tree still shows what the record says (the user did not swap the image or delete nodes)."""
    node = recorded_source_node(tree, record)
    if node is None or node.image is None:
        return False
    if record.scope == "ALL":
        return node.image.name == record.result
    blurred = tree.nodes.get(record.added[0]) if record.added else None
    return node.image.name == record.original and blurred is not None


def revert(tree, record: BlurRecord, *, restore_image: bool = True) -> None:
    """Undo `wire_all` or `wire_background` from its record; the tree is as before.

    With ``restore_image=False`` (a stale record: the user has since put
    another image on the node) the added nodes and links are undone but the
    node keeps the image it shows now.
    """
    env_node = recorded_source_node(tree, record)
    if env_node is None:
        raise WorldSetupError(f"the Environment Texture {record.node!r} that cubefilt changed is gone.")
    if ROLE in env_node:
        del env_node[ROLE]
    if record.scope == "ALL":
        if not restore_image:
            return
        original = bpy.data.images.get(record.original)
        if original is None:
            raise WorldSetupError(f"the original image {record.original!r} is gone from the file.")
        env_node.image = original
        if record.image_user_before is not None:  # an animated bake played its sequence through this node
            set_image_user(env_node, *record.image_user_before)
        return
    added = _added_nodes(tree, record)
    _remove_node_animation(tree, {node.name for node in added})
    for node in added:
        tree.nodes.remove(node)
    color = env_node.outputs["Color"]
    for target in record.targets:
        node = tree.nodes.get(target.node)
        if node is None:
            continue
        socket = next((s for s in node.inputs if s.identifier == target.socket), None)
        if socket is not None:
            link = tree.links.new(color, socket)
            if target.muted:
                link.is_muted = True
