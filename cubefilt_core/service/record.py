"""The record of a blur on a world: what was rewired, what was asked, what the run did.

The Blender add-on keeps one `BlurRecord` per world, as JSON in the ID
property ``world["cubefilt_record"]``; Revert needs nothing else to restore
the node tree, and the panel shows the last run from it. No Blender needed.

The JSON keys are the field names, in the order below. Three groups:

- the wiring (`NodeWiring`: what `wire_all` / `wire_background` changed):
  ``scope``, ``node``, ``original``, and for scope BACKGROUND ``added`` and
  ``targets``;
- the request: ``group`` ... ``notes``, always written (``region`` may be null);
- the run's figures: ``method`` ... ``plan``, written only when known (a
  preview has none; a reused result only those stamped on its image,
  `STAMPED_FIGURES`).

`BlurRecord.from_json` reads every record the add-on has written since its
first version (``profile`` came later: "uniform" when missing; a ``targets``
entry of an early record has no muted flag) and ignores unknown keys.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, NamedTuple

from ..errors import CubefiltError
from .request import SCOPES, blur_summary, format_degrees

if TYPE_CHECKING:  # only for annotations: importing the blur here would load every filter
    from ..blur import BlurInfo
    from .request import BlurRequest

__all__ = ["BlurRecord", "NodeWiring", "LinkTarget", "RecordError", "run_figures", "STAMPED_FIGURES"]

#: The run's figures kept on a result image too (``image["cubefilt_<name>"]``), so a reuse can still show them.
STAMPED_FIGURES: tuple[str, ...] = ("method", "seconds", "work_size", "grid")


class RecordError(CubefiltError, ValueError):
    """A stored record cannot be read: not JSON, a key missing, or a value of the wrong type."""


class LinkTarget(NamedTuple):
    """An input socket the Environment Texture's Color fed before scope BACKGROUND rewired it."""

    node: str  #: the node's name
    socket: str  #: the input socket's identifier
    muted: bool = False  #: whether the link was muted


@dataclasses.dataclass(frozen=True)
class NodeWiring:
    """What wiring a blurred image into a node tree changed (the first keys of a `BlurRecord`).

    Attributes
    ----------
    scope : str
        "ALL" (the Environment Texture shows the blurred image) or
        "BACKGROUND" (camera rays see it through added nodes).
    node : str
        Name of the Environment Texture node.
    original : str
        Name of the original image.
    added : tuple of str
        BACKGROUND: the nodes added (blurred texture, light path, mix); empty for ALL.
    targets : tuple of LinkTarget
        BACKGROUND: where the texture's Color went before; empty for ALL.
    """

    scope: str
    node: str
    original: str
    added: tuple[str, ...] = ()
    targets: tuple[LinkTarget, ...] = ()


@dataclasses.dataclass(frozen=True)
class BlurRecord:
    """The record of the last blur applied to a world.

    Attributes
    ----------
    scope, node, original, added, targets
        The wiring (`NodeWiring`).
    group : str
        Name of the node group holding the node; "" for the world's own tree.
    fake_user_before : bool
        The original image's fake user before the first blur (restored on revert).
    key : str
        The request key (`cubefilt_core.service.request.request_key`) the result answers.
    result : str
        Name of the blurred image.
    alpha : float
        Blur angle in degrees.
    requested_method : str
        The method asked for ("AUTO", "EXACT", ...).
    tolerance : float
        The tolerance asked for (relative L1 error).
    width : int
        Width of the blurred image in pixels.
    region : tuple of (x, y, z, half_deg) or None
        The cones computed (`cubefilt_core.region.region_to_list`); None: the whole sphere.
    notes : tuple of str
        Remarks for the artist, from the request and the run.
    profile : str
        Lens profile name ("uniform", "bright_rim", "bright_center").
    sequence : (first_frame, last_frame, images) or None
        An animated lens (`cubefilt_core.service.animation`): the result is an image
        sequence covering those frames, with that many distinct blurs;
        `alpha` is then the first group's blur and `key` the whole
        bake's. None for one still image.
    alpha_range : (smallest, largest) or None
        With `sequence`: the blur angles in degrees the shot's frames run
        between (their lenses', before grouping). None for one still image.
    image_user_before : (frame_start, frame_duration, frame_offset, auto_refresh) or None
        With `sequence` and scope ALL: the node's image-user settings before
        (restored on revert).
    method, seconds, work_size, grid, measured_error, computed_fraction, plan, outside_work_size
        The run's figures (`cubefilt_core.blur.BlurInfo`, `run_figures`):
        method that ran, wall time, working width, "cube" or "equirect",
        auto's measured error, share of the sphere computed, the plan's
        reason, the width the rest of the sky beyond the region was blurred
        at. None when not known (or, for the last, not blurred).
    """

    scope: str
    node: str
    original: str
    group: str
    fake_user_before: bool
    key: str
    result: str
    alpha: float
    requested_method: str
    tolerance: float
    width: int
    region: tuple[tuple[float, float, float, float], ...] | None
    notes: tuple[str, ...]
    profile: str = "uniform"
    added: tuple[str, ...] = ()
    targets: tuple[LinkTarget, ...] = ()
    sequence: tuple[int, int, int] | None = None
    image_user_before: tuple[int, int, int, bool] | None = None
    alpha_range: tuple[float, float] | None = None
    method: str | None = None
    seconds: float | None = None
    work_size: int | None = None
    grid: str | None = None
    measured_error: float | None = None
    computed_fraction: float | None = None
    plan: str | None = None
    outside_work_size: int | None = None

    @classmethod
    def for_request(cls, request: BlurRequest, wiring: NodeWiring, *, group: str, fake_user_before: bool,
                    result: str, notes: Sequence[str], figures: Mapping[str, object] | None = None) -> BlurRecord:
        """The record of `request` wired in as `wiring`, its result named `result`.

        `figures`: the run's (`run_figures`), or those stamped on a reused
        result; keys of the run's figures only.
        """
        figures = dict(figures or {})
        unknown = set(figures) - set(_FIGURES)
        if unknown:
            raise TypeError(f"figures must be among {', '.join(_FIGURES)}; got {', '.join(sorted(unknown))}.")
        if request.key is None:
            raise ValueError("request must have a key (prepare_request with source_digest); got key None.")
        region = request.region_list
        return cls(
            **_wiring_fields(wiring),
            group=group, fake_user_before=bool(fake_user_before), key=request.key, result=result,
            alpha=request.alpha_deg, profile=request.profile, requested_method=request.method,
            tolerance=request.tolerance, width=request.width,
            region=None if region is None else tuple((a, b, c, d) for a, b, c, d in region),
            notes=tuple(notes), **figures,
        )

    @property
    def wiring(self) -> NodeWiring:
        """The record's wiring part."""
        return NodeWiring(self.scope, self.node, self.original, self.added, self.targets)

    def with_wiring(self, wiring: NodeWiring) -> BlurRecord:
        """A copy of this record with another wiring (the same result wired in again)."""
        return dataclasses.replace(self, **_wiring_fields(wiring))

    def changed_settings(self, request: BlurRequest) -> tuple[str, ...]:
        """The settings, by the panel's names, in which `request` asks for another blur than this record's.

        "Blur" (the angle; not for an animated lens, whose record holds the
        shot's smallest), "Bokeh", "Method", "Accuracy" (Auto only), "Scope",
        "Resolution" (the output width). Empty: Blur would reuse this result.
        """
        changed = []
        if self.sequence is None and request.alpha_deg != self.alpha:
            changed.append("Blur")
        if request.profile != self.profile:
            changed.append("Bokeh")
        if request.method != self.requested_method:
            changed.append("Method")
        elif request.method == "AUTO" and request.tolerance != self.tolerance:
            changed.append("Accuracy")
        if request.scope != self.scope:
            changed.append("Scope")
        if request.width != self.width:
            changed.append("Resolution")
        return tuple(changed)

    def headline(self) -> str:
        """What the result is, for the panel: "forest.exr: the background blurred 4°, bright rim bokeh", or for an
        animated lens "forest.exr: the background blurred 0.34° to 4.1°, frames 1-24 in 22 distinct blurs"."""
        what = "the background" if self.scope == "BACKGROUND" else "the world"
        bokeh = "" if self.profile == "uniform" else f", {self.profile.replace('_', ' ')} bokeh"
        if self.sequence is None:
            return f"{self.original}: {what} blurred {format_degrees(self.alpha)}{bokeh}"
        first, last, images = self.sequence
        low, high = self.alpha_range if self.alpha_range is not None else (self.alpha, self.alpha)
        blur = format_degrees(high) if format_degrees(low) == format_degrees(high) else \
            f"{format_degrees(low)} to {format_degrees(high)}"
        frames = f"frame {first}" if first == last else f"frames {first}-{last}"
        return (f"{self.original}: {what} blurred {blur}{bokeh}, {frames} in {images} distinct "
                f"blur{'' if images == 1 else 's'}")

    def summary(self, reused: bool = False) -> str:
        """One line for the artist (`request.blur_summary`); unknown figures count as 0 s, all the sky."""
        return blur_summary(self.alpha, self.seconds if self.seconds is not None else 0.0,
                            self.computed_fraction if self.computed_fraction is not None else 1.0,
                            self.measured_error, reused)

    def to_json(self) -> str:
        """The record as JSON, with the keys the add-on has always written; inverse of `from_json`."""
        data: dict[str, object] = {"scope": self.scope, "node": self.node, "original": self.original}
        if self.scope == "BACKGROUND":
            data["added"] = list(self.added)
            data["targets"] = [[t.node, t.socket, t.muted] for t in self.targets]
        data.update(
            group=self.group, fake_user_before=self.fake_user_before, key=self.key, result=self.result,
            alpha=self.alpha, profile=self.profile, requested_method=self.requested_method,
            tolerance=self.tolerance, width=self.width,
            region=None if self.region is None else [list(cone) for cone in self.region],
            notes=list(self.notes),
        )
        if self.sequence is not None:
            data["sequence"] = list(self.sequence)
        if self.image_user_before is not None:
            data["image_user_before"] = list(self.image_user_before)
        if self.alpha_range is not None:
            data["alpha_range"] = list(self.alpha_range)
        data.update({name: getattr(self, name) for name in _FIGURES if getattr(self, name) is not None})
        return json.dumps(data)

    @classmethod
    def from_json(cls, text: str) -> BlurRecord:
        """Read a record written by `to_json` (or by the add-on before it); inverse of `to_json`.

        Raises
        ------
        TypeError
            `text` is not a str.
        RecordError
            (a ValueError) Not JSON, not an object, a key missing or a value
            of the wrong type; the message names the key.
        """
        if not isinstance(text, str):
            raise TypeError(f"a cubefilt record must be a JSON string; got {type(text).__name__}.")
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise RecordError(f"the cubefilt record is not valid JSON: {exc.msg} at character {exc.pos}; "
                              f"got {_clip(text)}.") from None
        if not isinstance(data, dict):
            raise RecordError(f"the cubefilt record must be a JSON object; got {type(data).__name__} {_clip(text)}.")
        scope = _read(data, "scope", _string)
        if scope not in SCOPES:
            raise RecordError(f"'scope' in the cubefilt record must be one of {', '.join(SCOPES)}; got {scope!r}.")
        background = scope == "BACKGROUND"  # only its wiring added nodes and moved links
        fields = {name: _read(data, name, read, required) for name, (read, required) in _READERS.items()}
        fields["added"] = _read(data, "added", _strings, background) if background else ()
        fields["targets"] = _read(data, "targets", _targets, background) if background else ()
        return cls(scope=scope, **{k: v for k, v in fields.items() if v is not _MISSING})


def run_figures(info: BlurInfo) -> dict[str, object]:
    """A finished run's figures for `BlurRecord.for_request`, from the blur's `BlurInfo`."""
    return {
        "method": info.method, "seconds": round(info.seconds, 3), "work_size": info.work_size, "grid": info.grid,
        "measured_error": info.measured_error, "computed_fraction": info.computed_fraction,
        "plan": info.plan.reason if info.plan is not None else "", "outside_work_size": info.outside_work_size,
    }


# -- reading: one check per value type, the key in every message ------------------------------------------------

_MISSING = object()
_FIGURES = ("method", "seconds", "work_size", "grid", "measured_error", "computed_fraction", "plan",
            "outside_work_size")


def _wiring_fields(wiring: NodeWiring) -> dict[str, object]:
    return {field.name: getattr(wiring, field.name) for field in dataclasses.fields(wiring)}


def _clip(text: str) -> str:
    return repr(text if len(text) <= 60 else text[:57] + "...")


def _fail(name: str, expected: str, value: object) -> RecordError:
    return RecordError(f"{name!r} in the cubefilt record must be {expected}; got {value!r}.")


def _string(name: str, value: object) -> str:
    if not isinstance(value, str):
        raise _fail(name, "a string", value)
    return value


def _flag(name: str, value: object) -> bool:
    if not isinstance(value, bool):
        raise _fail(name, "true or false", value)
    return value


def _integer(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(name, "an integer", value)
    return value


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(name, "a number", value)
    return float(value)


def _strings(name: str, value: object) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise _fail(name, "a list of strings", value)
    return tuple(value)


def _region(name: str, value: object) -> tuple[tuple[float, float, float, float], ...] | None:
    if value is None:
        return None
    if not isinstance(value, list):
        raise _fail(name, "null or a list of [x, y, z, half_deg]", value)
    cones = []
    for cone in value:
        if not (isinstance(cone, list) and len(cone) == 4):
            raise _fail(name, "null or a list of [x, y, z, half_deg]", value)
        x, y, z, half = (_number(name, v) for v in cone)
        cones.append((x, y, z, half))
    return tuple(cones)


def _sequence(name: str, value: object) -> tuple[int, int, int] | None:
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 3):
        raise _fail(name, "null or [first_frame, last_frame, images]", value)
    first, last, images = (_integer(name, v) for v in value)
    return first, last, images


def _alpha_range(name: str, value: object) -> tuple[float, float] | None:
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 2):
        raise _fail(name, "null or [smallest_deg, largest_deg]", value)
    low, high = (_number(name, v) for v in value)
    if not 0.0 <= low <= high:
        raise _fail(name, "null or [smallest_deg, largest_deg] with 0 <= smallest <= largest", value)
    return low, high


def _image_user(name: str, value: object) -> tuple[int, int, int, bool] | None:
    if value is None:
        return None
    if not (isinstance(value, list) and len(value) == 4):
        raise _fail(name, "null or [frame_start, frame_duration, frame_offset, auto_refresh]", value)
    return _integer(name, value[0]), _integer(name, value[1]), _integer(name, value[2]), _flag(name, value[3])


def _targets(name: str, value: object) -> tuple[LinkTarget, ...]:
    if not isinstance(value, list):
        raise _fail(name, "a list of [node, socket, muted]", value)
    targets = []
    for entry in value:
        # [node, socket] in early records; [node, socket, muted] since
        if not (isinstance(entry, list) and len(entry) in (2, 3)):
            raise _fail(name, "a list of [node, socket, muted]", value)
        muted = _flag(name, entry[2]) if len(entry) == 3 else False
        targets.append(LinkTarget(_string(name, entry[0]), _string(name, entry[1]), muted))
    return tuple(targets)


def _optional(read: Callable[[str, object], object]) -> Callable[[str, object], object]:
    return lambda name, value: None if value is None else read(name, value)


def _read(data: dict, name: str, read: Callable[[str, object], object], required: bool = True) -> object:
    if name not in data:
        if required:
            raise RecordError(f"the cubefilt record has no {name!r}; got the keys {', '.join(sorted(data))}.")
        return _MISSING
    return read(name, data[name])


#: Every key but the wiring's: (reader, required). Required: written by every version of the add-on.
_READERS: dict[str, tuple[Callable[[str, object], object], bool]] = {
    "node": (_string, True),
    "original": (_string, True),
    "group": (_string, True),
    "fake_user_before": (_flag, True),
    "key": (_string, True),
    "result": (_string, True),
    "alpha": (_number, True),
    "requested_method": (_string, True),
    "tolerance": (_number, True),
    "width": (_integer, True),
    "region": (_region, True),
    "notes": (_strings, True),
    "profile": (_string, False),
    "sequence": (_sequence, False),
    "image_user_before": (_image_user, False),
    "alpha_range": (_alpha_range, False),
    "method": (_optional(_string), False),
    "seconds": (_optional(_number), False),
    "work_size": (_optional(_integer), False),
    "grid": (_optional(_string), False),
    "measured_error": (_optional(_number), False),
    "computed_fraction": (_optional(_number), False),
    "plan": (_optional(_string), False),
    "outside_work_size": (_optional(_integer), False),
}
