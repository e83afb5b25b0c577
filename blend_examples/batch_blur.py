"""Blur a .blend's world HDRI with the cubefilt add-on and save the result as a new .blend.

With the blender binary (3.4 or later; the script's arguments follow ``--``)::

    blender -b scene.blend --python blend_examples/batch_blur.py -- --alpha 15 --output out.blend \\
        [--method auto] [--tolerance 0.005] [--scope BACKGROUND|ALL] [--resolution 0] [--storage external|packed]
    blender -b shot.blend --python blend_examples/batch_blur.py -- --animated [--frames 1-48] --output out.blend

With the bpy module::

    .venv/bin/python blend_examples/batch_blur.py --blend scene.blend --alpha 15 --output out.blend ...

The add-on comes from this repository (``addon/``, with ``cubefilt_core``
beside it). An already enabled cubefilt add-on (an installed extension the
blender binary loads with the user's preferences) is used as it is; where the
repository's add-on cannot be imported (the script copied elsewhere), an
installed extension or legacy add-on is enabled for the run. The script
prints which one it used.

The input .blend is never written: the file is first saved to a temporary
.blend in the output's folder; after the blur the result is written as an
EXR into ``cubefilt/`` beside the output (``--storage external``, the
default; ``--storage packed`` keeps it inside the .blend), and the file is
saved again and moved to ``--output`` in one step. The output keeps the
original image (packed or file-backed, as it was) and refers to the EXR by
a relative path.

With ``--animated`` every frame gets the blur of its own lens (a focus pull,
an f-stop change, a zoom): the shot (``--frames A-B``, default the scene's
frame range) is baked into an image sequence, one EXR per frame, in
``cubefilt/<world>/`` beside the output, which the world plays back; the
.blend then renders anywhere (``blender -b out.blend -a`` on a render farm)
without the add-on.

Exit status: 0 on success (the operator's report and a summary line are
printed), 2 for bad arguments, 1 when the blur fails (for example the
operator was cancelled); failures print one line ``batch_blur: error: ...``
on stderr and leave nothing at ``--output``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import sys
import tempfile
import traceback

import bpy

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROG = "batch_blur"
METHODS = ("auto", "exact", "angular", "block", "imitation")
SCOPES = ("BACKGROUND", "ALL")
PROFILES = ("uniform", "bright_rim", "bright_center")


class BatchError(Exception):
    """A failure with a one-line message for the user; `code` is the exit status (2: a usage error)."""

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code


def script_argv() -> list[str]:
    """The script's own arguments: after ``--`` under the blender binary, argv[1:] under the bpy module."""
    if not bpy.app.binary_path:
        return sys.argv[1:]
    return sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []


def one_line(text: object) -> str:
    return " ".join(str(text).split())


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line instead of usage + message; exit status 2
        raise SystemExit(_fail(f"{message} (see --help)", code=2))


def _fail(message: object, code: int = 1) -> int:
    sys.stdout.flush()
    print(f"{PROG}: error: {one_line(message)}", file=sys.stderr, flush=True)
    return code


def _float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite; got {text!r}")
    return value


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = _Parser(prog=PROG, description="Blur the world HDRI of a .blend with cubefilt; save as a new .blend.")
    parser.add_argument("--blend", help="input .blend (default under the blender binary: the file it opened)")
    parser.add_argument("--output", required=True, help="output .blend (never the input)")
    parser.add_argument("--alpha", type=_float,
                        help="full angle of the circle of confusion on the sky, degrees (0 < alpha <= 180)")
    parser.add_argument("--alpha-from-camera", action="store_true",
                        help="instead of --alpha: the scene camera's lens (focal length, f-stop, focus); with "
                             "--scope background and a camera that does not move, its frame as its own lens "
                             "renders it (plane of focus, blades, rotation, ratio)")
    parser.add_argument("--animated", action="store_true",
                        help="instead of --alpha: every frame the blur of its own lens, baked as an image sequence")
    parser.add_argument("--frames", help="with --animated: the frames to bake, as 1-48 or 1-10,20 (default: the "
                                         "scene's frame range)")
    parser.add_argument("--profile", type=str.lower, choices=PROFILES, default="uniform",
                        help="bokeh: uniform (default), bright_rim or bright_center (these need auto or exact)")
    parser.add_argument("--method", type=str.lower, choices=METHODS, default="auto", help="filter (default auto)")
    parser.add_argument("--tolerance", type=_float, default=0.005,
                        help="largest relative L1 error auto accepts, 0.0001 to 0.2 (default 0.005)")
    parser.add_argument("--scope", type=str.upper, choices=SCOPES, default="BACKGROUND",
                        help="BACKGROUND: only camera rays see the blur (default); ALL: the lighting too")
    parser.add_argument("--resolution", type=int, default=0,
                        help="output width: 0 keeps the HDRI's, else its width divided by a power of two")
    parser.add_argument("--storage", type=str.lower, choices=("external", "packed"), default="external",
                        help="external: the blurred EXR goes into cubefilt/ beside --output (default); "
                             "packed: inside the .blend")
    parser.add_argument("--debug", action="store_true", help="show the traceback of an unexpected error")
    args = parser.parse_args(argv)
    if sum((args.alpha is not None, args.alpha_from_camera, args.animated)) != 1:
        parser.error("give exactly one of --alpha DEG, --alpha-from-camera and --animated")
    if args.frames is not None and not args.animated:
        parser.error("--frames is for --animated")
    if args.animated and args.storage == "packed":
        parser.error("--animated writes an image sequence beside the output; --storage packed cannot hold it")
    # the operator's properties clamp out-of-range values silently: refuse them here instead
    if args.alpha is not None and not 0.0 < args.alpha <= 180.0:
        parser.error(f"--alpha must be in (0, 180] degrees; got {args.alpha:g}")
    if not 1e-4 <= args.tolerance <= 0.2:
        parser.error(f"--tolerance must be in [0.0001, 0.2]; got {args.tolerance:g}")
    if args.resolution < 0:
        parser.error(f"--resolution must be 0 or a positive width; got {args.resolution}")
    return args


def resolve_paths(args) -> tuple[str, str]:
    """(input, output) absolute paths, checked: input exists, output is a different .blend."""
    source = args.blend or bpy.data.filepath
    if not source:
        raise BatchError("no input .blend: give --blend FILE (or open one: blender -b FILE --python ...)", code=2)
    source = os.path.abspath(source)
    if not os.path.isfile(source):
        raise BatchError(f"input .blend not found: {source}")
    output = os.path.abspath(args.output)
    if not output.lower().endswith(".blend"):
        raise BatchError(f"--output must end in .blend; got {args.output!r}", code=2)
    if os.path.realpath(output) == os.path.realpath(source) or (
        os.path.exists(output) and os.path.samefile(output, source)
    ):
        raise BatchError(f"--output is the input .blend ({source}): give another path, the input is never written",
                         code=2)
    if os.path.isdir(output):
        raise BatchError(f"--output is a folder: {output}", code=2)
    return source, output


def _registered() -> str | None:
    """The module of the registered cubefilt operator, or None."""
    if "cubefilt_blur" not in dir(bpy.ops.world):
        return None
    cls = getattr(bpy.types, "WORLD_OT_cubefilt_blur", None)
    return getattr(cls, "__module__", "?")


def _enable_installed() -> str | None:
    """Enable an installed but not enabled cubefilt (extension in any repository, or legacy add-on)."""
    import addon_utils

    names = []
    extensions = getattr(bpy.context.preferences, "extensions", None)  # Blender 4.2+
    for repo in getattr(extensions, "repos", ()):
        if repo.enabled and os.path.isdir(os.path.join(repo.directory, "cubefilt")):
            names.append(f"bl_ext.{repo.module}.cubefilt")
    for folder in bpy.utils.script_paths(subdir="addons"):  # a legacy add-on (Blender 3.4-4.1)
        if os.path.isfile(os.path.join(folder, "cubefilt", "__init__.py")):
            names.append("cubefilt")
            break
    for name in names:
        if addon_utils.enable(name, default_set=False) is not None and _registered():
            return name
    return None


def load_operator() -> str:
    """Make the cubefilt operator available; returns where it comes from.

    An add-on already registered (an enabled extension, loaded with the user's
    preferences by the blender binary) is used as it is. Otherwise this
    repository's ``addon`` package is imported and registered (with the repo's
    ``cubefilt_core``); where that cannot be imported, an installed extension
    or legacy add-on is enabled for this run (the preferences are not changed).
    """
    module = _registered()
    if module is not None:
        return f"the enabled cubefilt add-on ({module})"
    inserted = REPO not in sys.path
    if inserted:
        sys.path.insert(0, REPO)
    try:
        import addon
    except ImportError as exc:
        if inserted:
            sys.path.remove(REPO)
        installed = _enable_installed()
        if installed is not None:
            return f"the installed cubefilt add-on ({installed})"
        raise BatchError(f"cannot import the cubefilt add-on from {REPO} ({one_line(exc)}), "
                         "and no cubefilt add-on or extension is installed") from None
    addon.register()
    return f"the add-on in {os.path.dirname(addon.__file__)}"


def addon_storage():
    """The `storage` module of the cubefilt add-on that registered the operator (this repo's or an installed one)."""
    package = bpy.types.WORLD_OT_cubefilt_blur.__module__.rsplit(".", 1)[0]
    return sys.modules[package + ".storage"]


def _remove(path: str) -> None:
    for candidate in (path, path + "1"):  # and any backup Blender made
        if os.path.exists(candidate):
            os.remove(candidate)


def blur(args, source: str, output: str) -> dict:
    """Open, blur, save; returns the world's cubefilt record."""
    if os.path.realpath(bpy.data.filepath or "") != os.path.realpath(source):
        try:
            bpy.ops.wm.open_mainfile(filepath=source, load_ui=False)
        except RuntimeError as exc:
            raise BatchError(f"cannot open {source}: {one_line(exc)}") from None
    where = load_operator()
    scene = bpy.context.scene
    if scene is None or scene.world is None:
        raise BatchError(f"scene {getattr(scene, 'name', '?')!r} of {source} has no world to blur")
    folder, name = os.path.split(output)
    created = not os.path.isdir(folder)
    os.makedirs(folder, exist_ok=True)
    stem = f".{os.path.splitext(name)[0]}.{os.getpid()}"
    working = os.path.join(folder, stem + ".working.blend")  # bpy.data.filepath during the blur
    final = os.path.join(folder, stem + ".final.blend")  # a new name: Blender makes no .blend1 backup
    done = False
    try:
        bpy.ops.wm.save_as_mainfile(filepath=working, check_existing=False)
        print(f"{PROG}: blurring {source} with {where}", flush=True)
        try:
            if args.animated:
                angle = {"lens": "ANIMATED", "frames": args.frames or ""}
            else:
                angle = {"alpha_from_camera": True} if args.alpha_from_camera else {"alpha": args.alpha}
            result = bpy.ops.world.cubefilt_blur(
                **angle, profile=args.profile.upper(), method=args.method.upper(), tolerance=args.tolerance,
                scope=args.scope, resolution=args.resolution,
            )
        except RuntimeError as exc:  # an ERROR report ("Error: ..."), or poll() failed
            message = one_line(exc)
            raise BatchError(message[len("Error: "):] if message.startswith("Error: ") else message) from None
        if "FINISHED" not in result:
            reason = getattr(bpy.types.WORLD_OT_cubefilt_blur, "last_reason", None)  # an expected outcome
            raise BatchError(
                reason or f"the cubefilt operator ended {sorted(result)[0] if result else 'without result'}"
            )
        if args.storage == "external":
            addon_storage().externalise_results(final, gather=True)
        bpy.ops.wm.save_as_mainfile(filepath=final, check_existing=False)
        os.replace(final, output)
        done = True
    finally:
        _remove(working)
        _remove(final)
        if not done and created and os.path.isdir(folder) and not os.listdir(folder):
            os.rmdir(folder)
    text = scene.world.get("cubefilt_record")
    return json.loads(text) if text else {}


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse_args(script_argv() if argv is None else argv)
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else 2
    try:
        source, output = resolve_paths(args)
        record = blur(args, source, output)
    except BatchError as exc:
        return _fail(exc, exc.code)
    except Exception as exc:  # noqa: BLE001 - one line for the user; --debug shows where
        if args.debug:
            traceback.print_exc()
        return _fail(f"{type(exc).__name__}: {exc}")
    image = bpy.data.images.get(record.get("result", ""))
    path = image.filepath if image is not None and image.filepath else "packed"
    if record.get("sequence"):
        first, last, images = record["sequence"]
        print(f"{PROG}: wrote {output}: {record.get('original')!r} blurred per frame, frames {first}-{last} "
              f"({images} distinct blurs, {record.get('seconds', 0):g} s) into the image sequence "
              f"{record.get('result')!r} ({path})", flush=True)
        return 0
    print(f"{PROG}: wrote {output}: {record.get('original')!r} blurred by {record.get('alpha', 0):g} degrees "
          f"(scope {record.get('scope')}, method {record.get('method', '?')}) into image "
          f"{record.get('result')!r} ({path})", flush=True)
    return 0


if __name__ == "__main__":
    code = main()
    if not bpy.app.binary_path:
        # Under the bpy module the process ends here. Its own exit handlers free the add-on's classes after
        # Python has shut down: bpy 4.2 crashes there (SIGSEGV), bpy 4.5 deadlocks. Everything is saved by
        # now, so leave without them and keep the exit code; the session's temporary folder, which they would
        # remove, is removed here (else each run leaves an empty blender_XXXXXX in the system's).
        sys.stdout.flush()
        sys.stderr.flush()
        session = os.path.normpath(bpy.app.tempdir)
        roots = {os.path.normpath(tempfile.gettempdir()),
                 os.path.normpath(bpy.context.preferences.filepaths.temporary_directory or tempfile.gettempdir())}
        # the folder Blender made for this session (mkdtemp's blender_XXXXXX), not one it fell back to
        if re.fullmatch(r"blender_\w{6}", os.path.basename(session)) and os.path.dirname(session) in roots:
            shutil.rmtree(session, ignore_errors=True)
        os._exit(code)
    if code:  # under blender, exit only on failure (the rest of its command line runs)
        sys.stdout.flush()
        sys.exit(code)
