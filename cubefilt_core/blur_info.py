"""What a blur did (`BlurInfo`), returned by `blur_cube` and `blur_equirect` with ``return_info=True``."""

from __future__ import annotations

import dataclasses

from .filters import BlockStats
from .planner import Plan
from .profiles import UNIFORM, Profile

__all__ = ["BlurInfo"]


@dataclasses.dataclass(frozen=True)
class BlurInfo:
    """What a blur did, returned with ``return_info=True``.

    Attributes
    ----------
    method : str
        The method that ran ("copy" when nothing needed doing).
    alpha_deg : float
        Full cone angle in degrees.
    face_size : int or None
        Face size N of the full-resolution cube (for an equirect through a
        cube: width / 4 unless given); None on the equirect grid.
    work_size : int
        Face size (on the equirect grid: image width) the filter actually ran
        at (smaller with "auto" when the result cannot show more detail).
    seconds : float
        Wall time of the filter (with ``outside="coarse"``, the blur of the rest of the sky included).
    notes : tuple of str
        Plain-language remarks for the user (e.g. why nothing was computed).
    stats : BlockStats or None
        The block method's classification counts (`cubefilt_core.filters.BlockStats`); None for the others.
    plan : Plan or None
        With ``method="auto"``: the plan that produced the result.
    measured_error : float or None
        With ``method="auto"``: relative L1 error against the full-resolution
        exact filter (on the equirect grid: the exact continuous cap mean of
        the source), measured on `check_texels` random texels or pixels.
    check_texels : int
        How many texels the self-check measured.
    computed_fraction : float
        Share of the sphere's solid angle that was computed (1.0 without
        ``where``; the rest was copied from the input).
    profile : Profile
        The lens profile of the kernel (`cubefilt_core.profiles`).
    grid : str
        Where the filter ran: "cube" (its faces) or "equirect" (the equirect
        grid itself, `blur_equirect` with "exact" or "auto"; `face_size` is
        then None and `work_size` the working image's width).
    outside_work_size : int or None
        With ``outside="coarse"``: the width the sky beyond the region was
        blurred at (a cheap preview of it); None otherwise.
    plate_window : tuple of 13 floats or None
        A camera's plate (`cubefilt_core.window_grid.WindowPlate`) the run
        returned instead of an equirect: its bounds (x_min, x_max, y_min,
        y_max) on the window plane, then the camera's right, up and forward
        axes; None otherwise.
    """

    method: str
    alpha_deg: float
    face_size: int | None
    work_size: int
    seconds: float
    notes: tuple[str, ...] = ()
    stats: BlockStats | None = None
    plan: Plan | None = None
    measured_error: float | None = None
    check_texels: int = 0
    computed_fraction: float = 1.0
    profile: Profile = UNIFORM
    grid: str = "cube"
    outside_work_size: int | None = None
    plate_window: tuple[float, ...] | None = None

    def to_dict(self) -> dict:
        """The info as plain JSON-able data (for a blur run in another process); inverse of `from_dict`."""
        data = dataclasses.asdict(self)
        data["notes"] = list(self.notes)
        data["stats"] = None if self.stats is None else self.stats._asdict()
        data["profile"] = {"name": self.profile.name, "weights": list(self.profile.weights)}
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "BlurInfo":
        """Inverse of `to_dict`."""
        data = dict(data)
        data["notes"] = tuple(data["notes"])
        data["plan"] = None if data["plan"] is None else Plan(**data["plan"])
        stats = data.get("stats")
        data["stats"] = None if not stats else BlockStats(**{k: tuple(v) if isinstance(v, list) else v
                                                             for k, v in stats.items()})
        profile = data["profile"]
        data["profile"] = Profile(profile["name"], tuple(profile["weights"]))
        window = data.get("plate_window")
        data["plate_window"] = None if window is None else tuple(float(v) for v in window)
        return cls(**data)
