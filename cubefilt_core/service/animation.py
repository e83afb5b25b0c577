"""An animated lens: the blur angle of every frame, frames grouped into images, and the baked image sequence.

A focus pull, an f-stop change or a zoom gives every frame its own circle of
confusion. cubefilt bakes such a shot into an image sequence, one file per
frame, which Blender's Environment Texture plays back (``source='SEQUENCE'``)
with no add-on needed where it renders (a farm node). The decisions, all
without bpy:

- `frame_alphas`: alpha (degrees) of every frame from that frame's lens
  (`FrameLens`: focal length, f-stop, focus distance, as
  `cubefilt_core.lens.camera_coc_angle_deg` reads them).
- `group_frames`: frames whose alpha differ by less than the blur can show
  share one image, blurred at their group's middle alpha. A blur at
  alpha (1 + e) differs from the blur at alpha by at most about 2 e of the
  image's contrast in relative L1 (the cap's area changes by 2 e, and the
  ring it gains averages no further from the mean than the whole range), so
  a group spans at most a relative ``tolerance`` of alpha and its middle is
  within ``tolerance / 2`` of every member: the error of sharing stays within
  the accuracy asked for (tested in ``tests/test_animation.py``).
- `group_region`: only the sky the group's frames see, plus the margin
  (`cubefilt_core.region.camera_region` over their camera poses).
- `group_cameras`: with the camera's own lens (`cubefilt_core.thin_lens`),
  a frame's image depends on every value of its camera (pose, lens, focus,
  aperture), so only frames whose cameras are equal share one: a focus pull
  or a pan is one image per frame.
- `sequence_path`, `place_frames`: the files, named by frame number as
  Blender's image sequences expect (``sky_0001.exr`` ...); the frames of one
  group are hard links to one file where the file system allows (copies
  otherwise), so a group costs its pixels once on disk.
- `parse_frames`: "1-48", "1,5,9", "10-20,30" as the batch script takes them.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from typing import NamedTuple

import numpy as np

from ..camera import Camera
from ..errors import InvalidCubeError
from ..lens import camera_coc_angle_deg
from ..region import Cone, camera_region

__all__ = [
    "FrameGroup",
    "FrameLens",
    "frame_alphas",
    "group_cameras",
    "group_frames",
    "group_region",
    "relative_alpha_spread",
    "parse_frames",
    "place_frames",
    "sequence_path",
]


class FrameLens(NamedTuple):
    """What a frame's camera gives the background: its lens, and what it sees.

    Attributes
    ----------
    frame : int
        Scene frame number.
    lens_mm : float
        Focal length in millimetres (``camera.data.lens``).
    fstop : float
        ``camera.data.dof.aperture_fstop``.
    focus_distance : float
        Focus distance in scene units (with a focus object: its depth along
        the view axis), > 0.
    corners : (4, 3) ndarray or None
        World directions through the frame's corners (None: the camera sees
        every direction, e.g. panoramic).
    """

    frame: int
    lens_mm: float
    fstop: float
    focus_distance: float
    corners: np.ndarray | None = None


class FrameGroup(NamedTuple):
    """Frames that share one blurred image.

    Attributes
    ----------
    alpha_deg : float
        The alpha the image is blurred with: the middle of the group's range.
    frames : tuple of int
        The frames, ascending.
    lowest_deg, highest_deg : float
        The smallest and largest alpha of the group's frames.
    """

    alpha_deg: float
    frames: tuple[int, ...]
    lowest_deg: float
    highest_deg: float


def frame_alphas(lenses: Iterable[FrameLens]) -> dict[int, float]:
    """alpha in degrees of every frame, from its lens as Cycles renders it (`camera_coc_angle_deg`).

    Raises `InvalidCubeError` naming the frame when its lens gives no alpha
    (focus at or behind the camera, a zero f-stop).
    """
    alphas: dict[int, float] = {}
    for lens in lenses:
        try:
            alphas[int(lens.frame)] = camera_coc_angle_deg(lens.lens_mm, lens.fstop, lens.focus_distance)
        except (TypeError, ValueError) as exc:
            raise InvalidCubeError(f"frame {lens.frame}: {exc}") from None
    if not alphas:
        raise InvalidCubeError("an animated blur needs at least one frame.")
    return alphas


def group_frames(alphas: dict[int, float], tolerance: float, smallest_deg: float = 0.0) -> list[FrameGroup]:
    """Frames grouped so that each group's image is within `tolerance` of every member's own blur.

    Parameters
    ----------
    alphas : dict frame -> alpha in degrees
        `frame_alphas`.
    tolerance : float
        The relative L1 accuracy of the blur, in (0, 1) (the panel's
        Accuracy): a group spans alpha from a to at most a (1 + tolerance), and
        its image is blurred at the middle of its span.
    smallest_deg : float
        Alphas at or below this (within a texel: nothing to blur) form one
        group whose image is the sharp source; its alpha_deg is 0.

    Returns
    -------
    list of FrameGroup, by ascending alpha; every frame is in exactly one.
    """
    if not 0.0 < tolerance < 1.0:
        raise InvalidCubeError(f"tolerance must be in (0, 1); got {tolerance!r}.")
    groups: list[FrameGroup] = []
    ordered = sorted(alphas.items(), key=lambda item: (item[1], item[0]))
    sharp = [(f, a) for f, a in ordered if a <= smallest_deg]
    if sharp:
        groups.append(FrameGroup(0.0, tuple(sorted(f for f, _ in sharp)), sharp[0][1], sharp[-1][1]))
    members: list[tuple[int, float]] = []
    for frame, alpha in (item for item in ordered if item[1] > smallest_deg):
        if members and alpha > members[0][1] * (1.0 + tolerance):
            groups.append(_group(members))
            members = []
        members.append((frame, alpha))
    if members:
        groups.append(_group(members))
    return groups


def _group(members: list[tuple[int, float]]) -> FrameGroup:
    low, high = members[0][1], members[-1][1]
    return FrameGroup(0.5 * (low + high), tuple(sorted(f for f, _ in members)), low, high)


def group_cameras(cameras: Mapping[int, Camera], smallest_deg: float = 0.0) -> list[FrameGroup]:
    """Frames grouped for the camera's own lens: those whose cameras are equal in every value share an image.

    Parameters
    ----------
    cameras : dict frame -> Camera
        Each frame's camera (`cubefilt_core.camera.Camera`, in the texture's directions).
    smallest_deg : float
        Frames whose on-axis alpha is at or below this (within a texel) form
        one group whose image is the sharp source; its alpha_deg is 0.

    Returns
    -------
    list of FrameGroup, by first frame (the sharp group first); a group's
    alpha is its camera's on-axis alpha, and every frame is in exactly one.
    """
    sharp = sorted(f for f, c in cameras.items() if c.alpha_deg <= smallest_deg)
    alike: dict[str, list[int]] = {}
    for frame in sorted(set(cameras) - set(sharp)):
        alike.setdefault(json.dumps(cameras[frame].to_dict(), sort_keys=True), []).append(frame)
    groups = [FrameGroup(cameras[f[0]].alpha_deg, tuple(f), cameras[f[0]].alpha_deg, cameras[f[0]].alpha_deg)
              for f in alike.values()]
    if sharp:
        alphas = [cameras[f].alpha_deg for f in sharp]
        groups.insert(0, FrameGroup(0.0, tuple(sharp), min(alphas), max(alphas)))
    return groups


def group_region(group: FrameGroup, lenses: Sequence[FrameLens], margin_deg: float) -> tuple[Cone, ...] | None:
    """The sky the group's frames see, widened by `margin_deg`; None when one of them sees everything."""
    wanted = set(group.frames)
    corners = [lens.corners for lens in lenses if lens.frame in wanted]
    if not corners or any(c is None for c in corners):
        return None
    return camera_region(corners, margin_deg)


def sequence_path(folder: str, stem: str, frame: int, extension: str = ".exr") -> str:
    """The file of `frame` in a baked sequence: ``folder/stem_0001.exr`` (four digits at least, as Blender pads)."""
    if frame < 0:
        raise InvalidCubeError(f"frame must be >= 0 for a file sequence; got {frame}.")
    return os.path.join(folder, f"{stem}_{frame:04d}{extension}")


def place_frames(written: str, frame_paths: Sequence[str]) -> int:
    """Make every path in `frame_paths` hold the file `written` (already complete): hard links, else copies.

    Each path is replaced atomically (a link or copy under a temporary name,
    then renamed over it), so a reader never sees a half-written frame.
    Returns the bytes written to disk (0 for links).
    """
    used = 0
    for path in frame_paths:
        if os.path.abspath(path) == os.path.abspath(written):
            continue
        temporary = f"{path}.part"
        if os.path.lexists(temporary):
            os.remove(temporary)
        try:
            os.link(written, temporary)
        except OSError:  # no hard links here (FAT, some network shares): a copy
            shutil.copyfile(written, temporary)
            used += os.path.getsize(temporary)
        os.replace(temporary, path)
    return used


def parse_frames(text: str) -> list[int]:
    """Frames from "A-B", "A", "A,B,C" or a mix ("1-10,20,30-32"), ascending and distinct.

    Raises `InvalidCubeError` saying what is allowed for anything else.
    """
    frames: set[int] = set()
    for part in str(text).replace(" ", "").split(","):
        bounds = part.split("-") if not part.startswith("-") else None
        try:
            if bounds is None or len(bounds) > 2 or not all(bounds):
                raise ValueError
            first, last = int(bounds[0]), int(bounds[-1])
        except ValueError:
            raise InvalidCubeError(
                f"frames must be like 1-48, 12 or 1-10,20 (non-negative frame numbers); got {text!r}."
            ) from None
        if last < first:
            raise InvalidCubeError(f"frames {part!r}: the range ends before it starts.")
        frames.update(range(first, last + 1))
    return sorted(frames)


def relative_alpha_spread(group: FrameGroup) -> float:
    """The largest relative alpha difference between the group's image and one of its frames (0 for one frame)."""
    if group.alpha_deg == 0.0:
        return 0.0
    return max(group.highest_deg / group.alpha_deg - 1.0, 1.0 - group.lowest_deg / group.alpha_deg)
