"""The `cubefilt` command line: blur, info, demo, bench.

Exit codes: 0 success, 2 usage error (argparse), 1 processing error, printed as
one line on stderr (the traceback only with ``--debug``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .blur import METHODS, blur_cube, blur_equirect
from .errors import CubefiltError
from .thin_lens import INTERPOLATIONS

__all__ = ["main"]


def _progress_bar(label: str, enabled: bool):
    """A progress callback drawing a one-line bar on stderr (when enabled)."""
    if not enabled:
        return None
    state = {"last": -1}

    def draw(fraction: float) -> None:
        percent = int(fraction * 100)
        if percent == state["last"]:
            return
        state["last"] = percent
        filled = percent // 4
        sys.stderr.write(f"\r{label} [{'#' * filled}{'.' * (25 - filled)}] {percent:3d}%")
        if percent >= 100:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return draw


def _input_paths(path: str, layout: str) -> list[str]:
    from .layout import face_file_paths

    if layout == "faces" or "{face}" in path:
        return face_file_paths(path)
    return [path]


def _lens_alpha(args: argparse.Namespace) -> float:
    """alpha of `blur`: --alpha, or the thin-lens angle of --lens/--fstop/--focus (usage error otherwise)."""
    from .lens import coc_angle_deg

    lens_flags = {"--lens": args.lens, "--fstop": args.fstop, "--focus": args.focus}
    given = [flag for flag, value in lens_flags.items() if value is not None]
    if args.alpha is not None:
        if given:
            args.usage_error(
                f"give either --alpha or --lens/--fstop/--focus, not both; got --alpha and {', '.join(given)}"
            )
        return args.alpha
    if not given:
        args.usage_error("the following arguments are required: --alpha (or --lens, --fstop and --focus together)")
    if len(given) < 3:
        missing = [flag for flag in lens_flags if flag not in given]
        args.usage_error(f"--lens, --fstop and --focus go together; missing {', '.join(missing)}")
    if not args.focus > args.lens * 1e-3:
        args.usage_error(f"--focus must exceed the focal length ({args.lens * 1e-3:g} m): a lens cannot focus "
                         f"closer than its focal length; got {args.focus:g}")
    alpha = coc_angle_deg(args.lens, args.fstop, args.focus)
    if not args.quiet:
        print(f"alpha {alpha:.4g} deg: a {args.lens:g} mm lens at f/{args.fstop:g} focused at {args.focus:g} m "
              f"(thin lens, alpha = 2 atan(f / (2 N s)))")
    return alpha


def _cmd_blur(args: argparse.Namespace) -> int:
    from .imageio import read_environment, write_environment

    if args.camera is not None:
        return _blur_for_camera(args)
    if args.plate is not None:
        args.usage_error("--plate goes with --camera")
    if args.interpolation is not None:
        args.usage_error("--interpolation goes with --camera")
    args.alpha = _lens_alpha(args)
    pixels, meta = read_environment(args.input, layout=args.layout)
    bar = _progress_bar("blurring", not args.quiet and sys.stderr.isatty())
    options = {"tolerance": args.tolerance} if args.method == "auto" else {}
    if args.threads is not None and args.method in ("auto", "exact"):
        options["threads"] = args.threads
    options["profile"] = args.profile
    options["nonfinite"] = args.nonfinite
    if meta.layout == "equirect":
        out, info = blur_equirect(
            pixels, args.alpha, args.method, face_size=args.size, progress=bar, return_info=True, **options
        )
    else:
        if args.size is not None and args.size != pixels.shape[1]:
            raise CubefiltError(
                f"--size applies to equirect input; this cube has face size {pixels.shape[1]}."
            )
        out, info = blur_cube(pixels, args.alpha, args.method, progress=bar, return_info=True, **options)
    protect = _input_paths(args.input, meta.layout)
    write_environment(args.output, out, meta, meta.layout, protect=protect)
    if not args.quiet:
        print(f"{args.output}: alpha {info.alpha_deg:g} deg, method {info.method}, {_resolution(info, out)}, "
              f"{info.seconds:.2f} s")
        if info.plan is not None and info.method != "copy":
            print(f"plan: {info.plan.reason}")
        if not info.profile.is_uniform:
            print(f"profile: {info.profile} (ring weights {', '.join(f'{w:.3g}' for w in info.profile.weights)})")
        if info.measured_error is not None:
            print(f"measured error: {info.measured_error:.3g} relative L1 on {info.check_texels} random samples "
                  f"(tolerance {info.plan.tolerance:g})")
        for note in info.notes:
            print(f"note: {note}")
        if info.outside_work_size is not None:
            work = info.outside_work_size
            print(f"outside the region: blurred at {work} x {work // 2} (a cheap preview of the rest of the sky)")
    return 0


def _blur_for_camera(args: argparse.Namespace) -> int:
    """`blur --camera FILE`: the background the camera's thin lens renders (`thin_lens.blur_for_camera`)."""
    from .camera import load_camera
    from .imageio import read_environment, write_environment
    from .thin_lens import blur_for_camera

    given = [flag for flag, value in (("--alpha", args.alpha), ("--lens", args.lens), ("--fstop", args.fstop),
                                      ("--focus", args.focus), ("--size", args.size)) if value is not None]
    if args.method != "auto":
        given.append("--method")
    if given:
        args.usage_error(f"--camera takes the lens from its file; drop {', '.join(given)}")
    if args.plate is not None and os.path.abspath(args.plate) in {os.path.abspath(args.input),
                                                                os.path.abspath(args.output)}:
        args.usage_error("--plate must name a new file, not IN or OUT")
    camera = load_camera(args.camera)
    pixels, meta = read_environment(args.input, layout=args.layout)
    if meta.layout != "equirect":
        raise CubefiltError(f"--camera needs an equirect input (a world texture); {args.input} is a {meta.layout}.")
    bar = _progress_bar("blurring", not args.quiet and sys.stderr.isatty())
    out, info = blur_for_camera(pixels, camera, profile=args.profile, nonfinite=args.nonfinite, threads=args.threads,
                                progress=bar, return_info=True, plate=args.plate is not None,
                                interpolation=args.interpolation or "Linear")
    protect = _input_paths(args.input, meta.layout)
    write_environment(args.output, out, meta, meta.layout, protect=protect)
    if args.plate is not None:
        _write_plate(args.plate, info.plate, protect + [args.output])
    if not args.quiet:
        where = ("the cap of its on-axis blur everywhere (a panoramic camera)" if info.path == "cap" else
                 f"its frame ({info.window_fraction:.1%} of the pixels) as its thin lens renders it, the rest with "
                 f"the cap of its on-axis blur")
        print(f"{args.output}: {camera.describe()} focused at {camera.focus_distance:g}, alpha {info.alpha_deg:.4g} "
              f"deg on the axis; {where}; {info.seconds:.2f} s")
        for note in info.notes:
            print(f"note: {note}")
    return 0


def _write_plate(path: str, plate, protect: list[str]) -> None:
    """The camera's plate as an image, and its geometry beside it (PATH + ".json"), both atomically."""
    import json

    from .atomic_file import write_atomically
    from .imageio import write_image

    write_image(path, plate.pixels, protect=protect)
    geometry = {"bounds": list(plate.bounds), "right": plate.right.tolist(), "up": plate.up.tolist(),
                "forward": plate.forward.tolist(),
                "lookup": "x = d.right / d.forward, y = d.up / d.forward; u = (x - x_min) / (x_max - x_min), "
                          "v = (y - y_min) / (y_max - y_min), row 0 of the image at v = 1; only where d.forward > 0"}
    write_atomically(path + ".json", lambda temp: Path(temp).write_text(json.dumps(geometry, indent=1), "utf-8"))


def _resolution(info, out: np.ndarray) -> str:
    """Where a blur ran, for people: the equirect grid and its working size, or the cube's face size."""
    if info.grid == "equirect":
        full = f"{out.shape[1]} x {out.shape[0]}"
        if info.work_size == out.shape[1]:
            return f"on the equirect grid at {full}"
        return f"on the equirect grid at {info.work_size} x {info.work_size // 2}, enlarged to {full}"
    at = f" (computed at {info.work_size})" if info.work_size != info.face_size else ""
    return f"cube face size {info.face_size}{at}"


def _cmd_info(args: argparse.Namespace) -> int:
    from .imageio import image_info

    info = image_info(args.input, layout=args.layout)
    for key, value in vars(info).items():
        if isinstance(value, float):
            value = f"{value:.6g}"
        print(f"{key}: {value}")
    return 0


def _cmd_demo(args: argparse.Namespace) -> int:
    from .data import EXAMPLE_HDRI
    from .imageio import ImageMeta, read_image, tonemap_preview, write_image

    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    img, meta = read_image(EXAMPLE_HDRI)
    bar = _progress_bar("blurring", not args.quiet and sys.stderr.isatty())
    start = time.perf_counter()
    blurred, info = blur_equirect(img, args.alpha, args.method, progress=bar, return_info=True)
    seconds = time.perf_counter() - start
    stem = f"forest_blur{args.alpha:g}"
    exr = out_dir / f"{stem}.exr"
    preview = out_dir / f"{stem}_preview.png"
    sheet = out_dir / "forest_before_after.png"
    write_image(exr, blurred, meta, protect=[EXAMPLE_HDRI])
    png = ImageMeta(colorspace="srgb", file_format="png", pixel_type="uint8", channels=3)
    write_image(preview, tonemap_preview(blurred), png)
    gap = np.ones((8, img.shape[1], 3), dtype=np.float32)
    # one exposure for both halves, so the two are comparable
    both = tonemap_preview(np.concatenate([img[..., :3], blurred[..., :3]], axis=0))
    sheet_pixels = np.concatenate([both[: img.shape[0]], gap, both[img.shape[0] :]], axis=0)
    write_image(sheet, sheet_pixels, png)
    if not args.quiet:
        print(f"blurred {EXAMPLE_HDRI.name} by alpha = {args.alpha:g} deg with {info.method} "
              f"({_resolution(info, blurred)}) in {seconds:.1f} s")
        for path in (exr, preview, sheet):
            print(f"wrote {path}")
        print(f"Pictures: {sheet} (before above, after below) and {preview}. In Blender: make extension, install "
              f"dist/cubefilt-*.zip (Edit > Preferences > Get Extensions > Install from Disk), then Properties > "
              f"World > Depth of Field Blur.")
    return 0


def _bench_table1(args: argparse.Namespace) -> int:
    """`cubefilt bench --table1`: the paper's three methods at its Table 1's configurations, whole up to N = 1024."""
    from .data import EXAMPLE_HDRI
    from .imageio import read_image
    from .tools.bench import (
        PAPER_TABLE1,
        TABLE1_SETTINGS,
        machine_description,
        run_benchmark,
        table1,
        table1_growth,
        table1_samples,
    )

    configs = list(PAPER_TABLE1)
    if args.sizes or args.alphas:
        configs = [(n, a) for n, a in configs if (not args.sizes or n in args.sizes)
                   and (not args.alphas or a in args.alphas)]
    images = {"forest": np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0)}
    log = (lambda line: None) if args.quiet else (lambda line: print(line, flush=True))
    start = time.perf_counter()
    rows = run_benchmark(images, configs, samples=100, budget_s=0.0, whole_up_to=1024, settings=TABLE1_SETTINGS,
                         log=log)
    samples = table1_samples(rows)
    text = (f"Machine: {machine_description()}. Command: cubefilt bench --table1 "
            f"({time.perf_counter() - start:.0f} s).\n\n{table1(rows)}\n\n{table1_growth(rows)}\n"
            + (f"\nExtrapolated (N > 1024):\n\n{samples}\n" if samples else ""))
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "table1.md").write_text(text, encoding="utf-8")
    if not args.quiet:
        print(text)
        print(f"wrote {out_dir / 'table1.md'}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from .data import EXAMPLE_HDRI, studio_hdri
    from .imageio import read_image
    from .tools.bench import PAPER_TABLE1, machine_description, plot_time_vs_error, run_benchmark
    from .tools.bench_equirect import EQUIRECT_CONFIGS, run_equirect_benchmark
    from .tools.bench_report import bench_report

    if args.goals:
        from .tools.bench_equirect import measure_goals

        measure_goals(np.maximum(read_image(EXAMPLE_HDRI)[0], 0.0))
        print(f"Machine: {machine_description()}.")
        return 0
    if args.table1:
        return _bench_table1(args)
    sources = {"forest": EXAMPLE_HDRI}
    if not args.quick and not args.only_example and studio_hdri("city") is not None:
        sources["city"] = studio_hdri("city")
    for path in args.input or []:
        sources[Path(path).stem] = Path(path)
    images = {name: np.maximum(read_image(path)[0], 0.0) for name, path in sources.items()}
    if args.sizes or args.alphas:
        configs = [(n, a) for n in (args.sizes or [128]) for a in (args.alphas or [15.0])]
        equirect_configs = [(w, a) for w in (args.widths or [1024]) for a in (args.alphas or [15.0])]
    elif args.quick:
        configs = [(64, 15.0), (96, 25.0), (128, 15.0), (512, 15.0)]
        equirect_configs = [(1024, 4.0), (1024, 15.0), (2048, 15.0)]
    else:
        configs = [(n, a) for n in (64, 128, 256) for a in (15.0, 25.0)] + list(PAPER_TABLE1)
        equirect_configs = list(EQUIRECT_CONFIGS)
    if args.widths:
        equirect_configs = [(w, a) for w in args.widths for a in (args.alphas or [4.0, 15.0])]
    samples = 100 if args.quick else 300
    budget = 10.0 if args.quick else args.budget
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    log = (lambda line: None) if args.quiet else (lambda line: print(line, flush=True))
    equirect_rows = run_equirect_benchmark(images, tuple(equirect_configs), samples=min(samples, 150),
                                           budget_s=budget, log=log)
    rows = run_benchmark(images, configs, samples=samples, subsamples=None, budget_s=budget, log=log)
    text = bench_report(equirect_rows, rows, samples, "cubefilt bench" + (" --quick" if args.quick else ""))
    (out_dir / "bench.md").write_text(text, encoding="utf-8")
    plot_time_vs_error(equirect_rows + rows, out_dir / "bench.png")
    if not args.quiet:
        print(text)
        print(f"wrote {out_dir / 'bench.md'} and {out_dir / 'bench.png'}")
    return 0


def _argument_type(convert: Callable[[str], float], kind: str, allowed: str, accepts: Callable[[float], bool]):
    """An argparse type: `convert` (float or int) of the text, which `accepts` must hold.

    The errors say what the value must be: `kind` when the text is not a
    number at all, `allowed` when it is one outside the range. NaN fails every
    comparison, so a range written as comparisons refuses it.
    """

    def parse(text: str) -> float:
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be {kind}; got {text!r}") from None
        if not accepts(value):
            raise argparse.ArgumentTypeError(f"must be {allowed}; got {text}")
        return value

    return parse


_alpha = _argument_type(float, "a number of degrees", "in (0, 180] degrees", lambda v: 0.0 < v <= 180.0)
_tolerance = _argument_type(float, "a number in (0, 1)", "in (0, 1) (relative L1 error)", lambda v: 0.0 < v < 1.0)
_size = _argument_type(int, "a positive integer", "a positive integer", lambda v: v >= 1)


def _positive(unit: str):
    """An argparse type: a positive finite number of `unit`."""
    kind = f"a positive number of {unit}"
    return _argument_type(float, kind, kind, lambda value: math.isfinite(value) and value > 0.0)


def _profile(text: str):
    """--profile: a name of `PROFILES`, or comma-separated ring weights (innermost first)."""
    from .profiles import PROFILES, check_profile

    if text in PROFILES:
        return check_profile(text)
    try:
        weights = [float(part) for part in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"must be {', '.join(PROFILES)} or comma-separated ring weights (w1,w2,...); got {text!r}"
        ) from None
    try:
        return check_profile(weights)
    except (ValueError, TypeError) as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of `cubefilt` (subcommands blur, info, demo, bench)."""
    layouts = ("auto", "equirect", "hcross", "vcross", "faces")
    parser = argparse.ArgumentParser(
        prog="cubefilt",
        description="Depth-of-field blur of HDRI environment maps on the sphere (a cone of angle alpha).",
    )
    parser.add_argument("--debug", action="store_true", help="show the traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    blur = sub.add_parser("blur", help="blur an environment map",
                          description="Blur IN by a cone of full angle --alpha (or the blur of a lens: --lens, "
                                      "--fstop, --focus) and write OUT in the same layout.")
    blur.add_argument("input", metavar="IN", help="equirect (2:1), cross (4:3 or 3:4) or six faces (name_{face}.exr)")
    blur.add_argument("output", metavar="OUT", help="output file (never the input); the format follows the extension")
    blur.add_argument("--alpha", type=_alpha, default=None, help="full cone opening angle in degrees, in (0, 180]")
    blur.add_argument("--lens", type=_positive("millimetres"), default=None, metavar="MM",
                      help="instead of --alpha: focal length in mm (with --fstop and --focus)")
    blur.add_argument("--fstop", type=_positive("f-stops"), default=None, metavar="N",
                      help="instead of --alpha: f-number N, aperture = focal length / N")
    blur.add_argument("--focus", type=_positive("metres"), default=None, metavar="M",
                      help="instead of --alpha: focus distance in metres, beyond the focal length; "
                           "alpha = 2 atan(f / (2 N s))")
    blur.add_argument("--camera", default=None, metavar="FILE",
                      help="instead of --alpha: a camera as JSON (cubefilt_core.camera.Camera's fields: rotation or "
                           "rotation_euler_deg, lens_mm, sensor, resolution, shift, focus_distance, fstop, blades, "
                           "blade_rotation_deg, ratio, type); blurs its frame as Cycles' thin lens renders it, "
                           "aperture shape included")
    blur.add_argument("--plate", default=None, metavar="PLATE",
                      help="with --camera: also write the frame's plate (the blur on the camera's window plane, "
                           "finer than the equirect, for the camera's rays to read) to PLATE, its geometry to "
                           "PLATE.json")
    blur.add_argument("--interpolation", choices=INTERPOLATIONS, default=None,
                      help="with --camera: how the renderer reads IN (the world texture's interpolation; Linear)")
    blur.add_argument("--method", choices=METHODS, default="auto",
                      help="filter method (default: auto). exact: the continuous cap mean, on the equirect grid itself "
                           "for an equirect (on the faces for a cube); auto: exact at the lowest resolution that meets "
                           "--tolerance, checked against the source; angular, block, imitation: the paper's cube-face "
                           "methods (an equirect goes through a cube of --size)")
    blur.add_argument("--size", type=_size, default=None,
                      help="with --method angular, block or imitation on an equirect: the cube's face size in texels "
                           "(default: width / 4)")
    blur.add_argument("--tolerance", type=_tolerance, default=0.005,
                      help="with --method auto: the relative L1 error to meet (default: 0.005)")
    blur.add_argument("--threads", type=_size, default=None,
                      help="threads for exact and auto (default: all cores); the result does not depend on it")
    blur.add_argument("--profile", type=_profile, default="uniform",
                      metavar="uniform|bright_rim|bright_center|w1,w2,...",
                      help="radial brightness of the disk (lens profile): a name, or weights of equal-angle rings "
                           "from the centre out (per unit solid angle; any scale); other than uniform needs "
                           "--method exact or auto (default: uniform)")
    blur.add_argument("--layout", choices=layouts, default="auto", help="input layout (default: from the shape)")
    blur.add_argument("--nonfinite", choices=("error", "zero"), default="error",
                      help="NaN/Inf pixels: 'error' stops with their count and the first one's position, "
                           "'zero' blurs them as 0 (default: error)")
    blur.add_argument("--quiet", action="store_true", help="print nothing on success")
    blur.set_defaults(run=_cmd_blur, usage_error=blur.error)

    info = sub.add_parser("info", help="describe an environment map",
                          description="Print layout, size, range, dynamic range and the count of NaN/Inf values.")
    info.add_argument("input", metavar="IN")
    info.add_argument("--layout", choices=layouts, default="auto", help="input layout (default: from the shape)")
    info.set_defaults(run=_cmd_info)

    demo = sub.add_parser("demo", help="blur the bundled example HDRI",
                          description="Blur the bundled forest HDRI and write an EXR, a tonemapped PNG preview and "
                                      "a before/after sheet.")
    demo.add_argument("--out", default="out", help="output folder (default: out)")
    demo.add_argument("--alpha", type=_alpha, default=15.0, help="full cone angle in degrees (default: 15)")
    demo.add_argument("--method", choices=METHODS, default="auto", help="filter method, as for blur (default: auto)")
    demo.add_argument("--quiet", action="store_true", help="print nothing on success")
    demo.set_defaults(run=_cmd_demo)

    bench = sub.add_parser("bench", help="time against error of every method",
                           description="Run blur_equirect (the equirect engine and the old cube round trip) on "
                                       "equirects from 1024 x 512 to 8192 x 4096, and every cube method on cube maps "
                                       "at several face sizes (the paper's Table 1 among them); measure wall time "
                                       "and error against the continuous cap mean; write bench.md (tables) and "
                                       "bench.png (log time vs log error).")
    bench.add_argument("--quick", action="store_true", help="a small run (a few minutes)")
    bench.add_argument("--goals", action="store_true",
                       help="measure the equirect engine's speed goals instead (1024 x 512 against the cube round "
                            "trip and cmft; 8192 x 4096 auto and exact)")
    bench.add_argument("--table1", action="store_true",
                       help="the paper's Table 1: ФУМ (angular), БМ (block) and ИР (imitation) at its configurations, "
                            "whole runs up to N = 1024, N = 2048 extrapolated from samples that agree within 20 %% "
                            "(about an hour); writes table1.md (--sizes, --alphas pick configurations)")
    bench.add_argument("--input", action="append", help="also use this equirect HDRI (repeatable)")
    bench.add_argument("--only-example", action="store_true",
                       help="use only the bundled forest HDRI (by default the full run adds Blender's city HDRI)")
    bench.add_argument("--sizes", type=_size, nargs="+", default=None,
                       help="cube face sizes instead of the default set")
    bench.add_argument("--widths", type=_size, nargs="+", default=None,
                       help="equirect widths (powers of two times the source's or halvings) instead of the "
                            "default set")
    bench.add_argument("--alphas", type=_alpha, nargs="+", default=None,
                       help="cone angles in degrees instead of the default set")
    bench.add_argument("--budget", type=float, default=60.0,
                       help="seconds above which a per-texel method is timed on samples and extrapolated "
                            "(default: 60)")
    bench.add_argument("--out", default="out/bench", help="output folder (default: out/bench)")
    bench.add_argument("--quiet", action="store_true", help="print nothing on success")
    bench.set_defaults(run=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 1 error, 2 usage)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.run(args)
    except (CubefiltError, ValueError, TypeError, OSError, MemoryError) as error:
        if args.debug:
            raise
        message = str(error).splitlines()[0] if str(error) else type(error).__name__
        print(f"cubefilt: error: {message}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("cubefilt: interrupted", file=sys.stderr)
        return 1
