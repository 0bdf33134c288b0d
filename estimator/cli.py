"""The ``sunlit`` command line: one entry point, one subcommand per job.

Each subcommand's module is imported only when it runs, so ``sunlit --help`` stays fast and the sky tools
work without torch or bpy being imported.
"""

from __future__ import annotations

import os
import sys

# Run as a program (the ``sunlit`` script or ``python -m estimator.cli``), not imported by a test or a library:
# a Ctrl-C before main() takes over, or after it is done, is then one line and exit 130 too.
_SCRIPT = (__name__ == "__main__" or os.path.splitext(os.path.basename(sys.argv[0] if sys.argv else ""))[0] == "sunlit"
           ) and "__mp_main__" not in sys.modules  # not in a multiprocessing worker that imports the script
if _SCRIPT:
    import signal

    def _interrupted_while_starting(signum, frame):  # before main() takes over (and after it hands back)
        out = sys.modules.get("estimator.outputs")
        landed = out is not None and out.outputs_landed()  # too late to undo the command: end as it would have
        try:
            sys.stdout.flush()
        finally:
            if not landed:
                os.write(2, b"sunlit: interrupted\n")
            os._exit(_EXIT_CODE[0] if landed else 130)

    signal.signal(signal.SIGINT, _interrupted_while_starting)
_EXIT_CODE = [0]  # the finished command's status, for a Ctrl-C in the process's last moments (_exit_now)

# Numpy work here is many small matrix products (crop resampling); OpenBLAS threads spinning against torch's
# and Cycles' threads made them up to 100x slower on 2 cores. Torch keeps its own thread pool.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# OpenMP threads (torch, scikit-learn's forest and mean shift) that wait by spinning made them 2 to 20 times
# slower on a busy 2-core machine; waiting threads sleep instead (set OMP_WAIT_POLICY to override).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import argparse  # noqa: E402
import json  # noqa: E402

from . import package_version  # noqa: E402
from .bounds import MAX_LM_BETA, MAX_LM_KAPPA, MAX_SKY_WIDTH, int_arg  # noqa: E402
from .core.errors import SunlitError, one_line  # noqa: E402

# what a missing module means: the install profile (extra) that brings it
EXTRAS = {"torch": "train", "torchvision": "train", "onnx": "train", "bpy": "render", "trimesh": "render",
          "ray": "ray"}


def _cmd_sun_position(args) -> int:
    from .core.solar import solar_position

    pos = solar_position(args.lat, args.lon, args.time, args.elevation, args.pressure, args.temperature,
                         args.delta_t)
    if args.json:
        print(json.dumps(pos.as_dict(), indent=2))
    else:
        x, y, z = pos.sun_world
        print(f"zenith_deg     {pos.zenith_deg:.5f}\nazimuth_deg    {pos.azimuth_deg:.5f}\n"
              f"elevation_deg  {pos.elevation_deg:.5f}\nsun_world      [{x:.6f}, {y:.6f}, {z:.6f}]")
    return 0


def _cmd_sky(args) -> int:
    import numpy as np

    from .core.geometry import sun_vector
    from .core.sky import LMParams, check_turbidity, render_lm, render_preetham
    from .exr import write_exr

    if not str(args.out).lower().endswith(".exr"):
        raise SunlitError(f"--out: {args.out} must be an .exr file")
    from .outputs import check_output_file

    check_output_file(args.out, "--out")  # a folder, a pseudo file system or a read-only place: before the work
    check_turbidity(args.turbidity)
    if not -90.0 <= args.sun_elevation <= 90.0:
        raise SunlitError(f"--sun-elevation: {args.sun_elevation:g} is outside [-90, 90] degrees")
    if args.sun_elevation < 0:  # Preetham's zenith luminance turns negative there; LM's sky term is Preetham's
        raise SunlitError(f"--sun-elevation: {args.sun_elevation:g} puts the sun below the horizon, where the "
                          f"{args.model} sky has no daylight (its radiance turns negative); give 0 to 90 degrees")
    if args.model == "preetham":  # the Lalonde-Matthews parameters would do nothing: refused, not ignored
        given = [f"--{k.replace('_', '-')}" for k in ("w_sun", "w_sky", "beta", "kappa") if getattr(args, k) is not None]
        if given:
            raise SunlitError(f"{given[0]}: a Lalonde-Matthews parameter; it needs --model lm (the Preetham sky takes "
                              f"only --turbidity)")
        img = render_preetham(args.width, sun_vector(args.sun_elevation, args.sun_azimuth), args.turbidity)
    else:
        for flag, value, hi in (("--beta", args.beta, MAX_LM_BETA), ("--kappa", args.kappa, MAX_LM_KAPPA)):
            if value is not None and np.isfinite(value) and value > hi:  # NaN and inf are LMParams' to name
                raise SunlitError(f"{flag}: {value:g} is above {hi:g}, outside any sky the model describes")
        defaults = LMParams()
        params = LMParams(args.sun_elevation, args.sun_azimuth, args.turbidity,
                          tuple(args.w_sun) if args.w_sun else defaults.w_sun,
                          tuple(args.w_sky) if args.w_sky else defaults.w_sky,
                          args.beta if args.beta is not None else defaults.beta,
                          args.kappa if args.kappa is not None else defaults.kappa)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is the line below, not numpy's warning
            img = render_lm(args.width, params)
    if not np.isfinite(img).all():
        raise SunlitError(f"the {args.model} sky at elevation {args.sun_elevation:g} deg, turbidity "
                          f"{args.turbidity:g} has non-finite radiance; nothing written")
    negative = img < 0
    if negative.any():  # Preetham's xyY lies outside the sRGB gamut near a low sun: light is never negative
        print(f"warning: clamped {int(negative.any(axis=-1).sum())} of {img.shape[0] * img.shape[1]} pixels with "
              f"negative linear sRGB radiance (down to {float(img.min()):.3g}, colours outside the sRGB gamut) to 0",
              file=sys.stderr)
        img = np.maximum(img, 0)
    from .outputs import PendingOutputs

    with PendingOutputs() as pending:  # a Ctrl-C before the sky lands leaves --out as it was
        write_exr(pending.stage(args.out, "--out"), img)
        pending.commit()
    print(f"wrote {args.out} ({img.shape[1]}x{img.shape[0]}, {args.model})")
    return 0


class _VersionAction(argparse.Action):
    """``--version``, looked up only when asked for (the lookup imports importlib.metadata: 0.1 s)."""

    def __call__(self, parser, namespace, values, option_string=None):
        print(f"sunlit {package_version()}")
        parser.exit()


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``sunlit`` parser. ``command``: the subcommand about to run, when known; one that this package
    registers whole (``estimate``) then skips the other packages' entry points, whose lookup
    (``importlib.metadata``) alone costs a tenth of a second of the estimate's start-up."""
    p = _Parser(
        prog="sunlit",
        description="Estimate where the sun is from ordinary outdoor footage, render synthetic training data "
                    "with Blender, and compute sun positions and skies. Angles are in degrees; the world "
                    "frame is Blender's (+Z up, +Y north, +X east).",
    )
    p.add_argument("--version", action=_VersionAction, nargs=0, help="show the version and exit")
    p.add_argument("--debug", action="store_true",
                   help="show the full traceback of an error (also: environment variable SUNLIT_DEBUG=1)")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    sp = sub.add_parser("sun-position", help="topocentric sun position (NREL SPA via pvlib)",
                        description="Topocentric solar position with atmospheric refraction (NREL SPA).")
    sp.add_argument("--lat", type=float, required=True, help="latitude in degrees, north positive")
    sp.add_argument("--lon", type=float, required=True, help="longitude in degrees, east positive")
    sp.add_argument("--time", required=True, help="ISO 8601 time with its UTC offset, e.g. 2003-10-17T12:30:30-07:00")
    sp.add_argument("--elevation", type=float, default=0.0, help="site elevation in metres (default 0)")
    sp.add_argument("--pressure", type=float, default=1013.25, help="air pressure in mbar (default 1013.25)")
    sp.add_argument("--temperature", type=float, default=12.0, help="air temperature in C (default 12)")
    sp.add_argument("--delta-t", type=float, default=67.0, help="TT - UT1 in seconds (default 67)")
    sp.add_argument("--json", action="store_true", help="print JSON")
    sp.set_defaults(func=_cmd_sun_position)

    sk = sub.add_parser("sky", help="render a Preetham or Lalonde-Matthews sky as an equirectangular EXR",
                        description="Write a W x W/2 linear equirectangular EXR that loads into a Blender "
                                    "World's Environment Texture with the sun where the sun lamp points.")
    sk.add_argument("--model", choices=["preetham", "lm"], required=True)
    sk.add_argument("--sun-elevation", type=float, required=True, help="degrees above the horizon")
    sk.add_argument("--sun-azimuth", type=float, required=True, help="degrees clockwise from north")
    sk.add_argument("--turbidity", type=float, required=True, help="Preetham turbidity, 1.7 to 10")
    sk.add_argument("--w-sun", type=float, nargs=3, metavar=("R", "G", "B"), help="LM sun colour weight")
    sk.add_argument("--w-sky", type=float, nargs=3, metavar=("R", "G", "B"), help="LM sky colour weight")
    sk.add_argument("--beta", type=float, help=f"LM sun-shape beta (> 0, at most {MAX_LM_BETA:g})")
    sk.add_argument("--kappa", type=float, help=f"LM sun-shape kappa (> 0, at most {MAX_LM_KAPPA:g})")
    sk.add_argument("--width", type=int_arg(4, MAX_SKY_WIDTH), required=True,
                    help=f"image width in pixels (even, 4 to {MAX_SKY_WIDTH}); height is W/2")
    sk.add_argument("--out", required=True, help="output .exr file")
    sk.set_defaults(func=_cmd_sky)

    groups: dict = {}  # subcommand groups that later modules add to (``train``, ``eval``)
    for register in _optional_commands(command):
        register(sub, groups)
    return p


COMMAND_GROUP = "sunlit.commands"  # entry points: name "NN-what" (registered in NN order) -> module:register


OWN_COMMANDS = {"estimate"}  # subcommands that estimator.cli_estimate registers whole (its train and eval
# groups take other packages' subcommands, so those still go through the entry points)


def _optional_commands(command: str | None = None) -> list:
    """The ``register(sub, groups)`` of the subcommands that other packages declare as ``sunlit.commands``
    entry points (pyproject.toml), in the order of their names (later ones add to the groups of earlier
    ones). The root imports none of them by name, so no arrow runs from here to datagen or the add-on.
    Nothing is kept between calls, so :func:`main` can run twice in one process."""
    if command in OWN_COMMANDS:
        from .cli_estimate import register

        return [register]
    from importlib.metadata import entry_points

    eps = sorted(entry_points(group=COMMAND_GROUP), key=lambda e: e.name)
    if not eps:  # a source tree that was never installed: its own cli_estimate at least
        from .cli_estimate import register

        return [register]
    return [e.load() for e in eps]


def _command(argv: list[str] | None) -> str | None:
    """The subcommand named on a command line (its first word that is not an option), or None."""
    args = sys.argv[1:] if argv is None else argv
    return next((a for a in args if not a.startswith("-")), None)


class _Parser(argparse.ArgumentParser):
    """argparse with its refusals on one line, like every other error of the command line."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _on_sigint(signum, frame):
    """Ctrl-C: recorded (so that one swallowed on its way up, e.g. in a finaliser, still ends the command with
    130 and no outputs moved into place), then raised as KeyboardInterrupt for :func:`main` to report. Exit 130
    means nothing landed: once the command's outputs are in place (:func:`estimator.outputs.outputs_landed`)
    a Ctrl-C cannot undo them, and the command ends as it would have."""
    from .outputs import note_interrupt, outputs_landed

    if outputs_landed():
        return
    note_interrupt()
    raise KeyboardInterrupt


def _quiet_interrupts(hook):
    """A ``sys.unraisablehook`` that says nothing of a KeyboardInterrupt raised in a finaliser (CPython prints
    "Exception ignored in ..." and goes on; :func:`main` reports the interrupt itself)."""
    def quiet(unraisable):
        if not isinstance(unraisable.exc_value, KeyboardInterrupt):
            hook(unraisable)
    return quiet


def main(argv: list[str] | None = None) -> int:
    """Run one command; its refusals are one line on stderr (exit 2), and a Ctrl-C at any moment, while the
    subcommands' modules are imported included, is one line and exit 130.

    Run as a program, it ends the process itself once the command is done (atexit callbacks run, output flushed):
    the interpreter's own teardown of torch, ONNX Runtime and the rest took 0.3 to 0.5 s of a 5 s estimate, and a
    Ctrl-C in it was lost (exit 0) or killed the process without a word."""
    if not _SCRIPT:
        return _main(argv)
    try:
        code = _main(argv)
    except SystemExit as exc:  # argparse's --help, --version and refusals
        code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        if isinstance(exc.code, str):
            print(exc.code, file=sys.stderr)
    except BrokenPipeError:  # while argparse printed the help into a pipe whose reader had gone
        code = _reader_gone()
    _exit_now(code)


PIPE_CLOSED = 141  # 128 + SIGPIPE: the status of a program whose output pipe's reader went away (| head)


def _stdout_closed() -> bool:
    """Whether standard output is a pipe whose reader has gone (polled, without writing to it)."""
    import select

    try:
        p = select.poll()
        p.register(sys.stdout.fileno(), select.POLLOUT)
        return any(ev & select.POLLERR for _, ev in p.poll(0))
    except (AttributeError, OSError, ValueError):  # no poll (Windows), no real stdout: the error's word
        return True


def _reader_gone() -> int:
    """The reader of standard output went away (``sunlit ... | head``): nothing more to say, and nothing to
    say it to; the rest of the output goes nowhere, so the final flush cannot fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return PIPE_CLOSED


def _exit_now(code: int) -> None:
    import atexit

    from .outputs import interrupted

    _EXIT_CODE[0] = code
    try:
        atexit._run_exitfuncs()  # what the interpreter would run first at exit (e.g. Ray's shutdown)
        if interrupted() and code == 0:  # a Ctrl-C after the command's own end (none once its outputs landed)
            print("sunlit: interrupted", file=sys.stderr)
            code = 130
    finally:
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except BrokenPipeError:  # the output was buffered until now: its reader had gone (| head)
                if stream is sys.stdout:
                    code = _reader_gone()
            except (OSError, ValueError):
                pass
        os._exit(code)


def _main(argv: list[str] | None) -> int:
    import signal
    import threading

    from .outputs import clear_interrupt

    clear_interrupt()
    in_main_thread = threading.current_thread() is threading.main_thread()
    old_handler = signal.signal(signal.SIGINT, _on_sigint) if in_main_thread else None
    old_hook = sys.unraisablehook
    sys.unraisablehook = _quiet_interrupts(old_hook)
    command, debug = None, os.environ.get("SUNLIT_DEBUG", "") not in ("", "0")
    try:
        parser = build_parser(_command(argv))
        args = parser.parse_args(argv)
        command, debug = args.command, debug or args.debug
        if not getattr(args, "func", None):
            parser.print_help()
            return 0
        return _run(args)
    except KeyboardInterrupt:
        if debug:
            raise
        print(f"sunlit{' ' + command if command else ''}: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.unraisablehook = old_hook
        if old_handler is not None:
            signal.signal(signal.SIGINT, old_handler)


def _call(args) -> int:
    """The command's exit status; a Ctrl-C that a library swallowed, or turned into another exception on its way
    up (a killed subprocess, a worker's error), is a KeyboardInterrupt again."""
    from .outputs import interrupted

    try:
        code = int(args.func(args) or 0)
    except KeyboardInterrupt:
        raise
    except BaseException as exc:
        if interrupted():
            raise KeyboardInterrupt from exc
        raise
    if interrupted():
        raise KeyboardInterrupt
    return code


def _run(args) -> int:
    debug = args.debug or os.environ.get("SUNLIT_DEBUG", "") not in ("", "0")
    try:
        return _call(args)
    except SunlitError as exc:
        _traceback(debug)
        print(f"sunlit {args.command}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        top = (exc.name or "").split(".")[0]
        if top not in EXTRAS:
            raise
        _traceback(debug)
        print(f"sunlit {args.command}: error: this needs {top}, which comes with the sunlit[{EXTRAS[top]}] extra: "
              f"pip install 'sunlit[{EXTRAS[top]}]'", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        raise
    except BrokenPipeError:
        if debug or not _stdout_closed():  # another pipe (a child's): an error like any other
            raise
        return _reader_gone()
    except OSError as exc:  # a file system refused something the checks could not foresee
        _traceback(debug)
        where = f" ({exc.filename})" if getattr(exc, "filename", None) else ""
        print(one_line(f"sunlit {args.command}: error: {exc.strerror or exc}{where}"), file=sys.stderr)
        return 1
    except Exception as exc:
        _traceback(debug)
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        hint = "" if debug else " (run with --debug for the traceback)"
        print(one_line(f"sunlit {args.command}: error: unexpected {type(exc).__name__}: {msg}{hint}"),
              file=sys.stderr)
        return 1


def _traceback(debug: bool) -> None:
    """With --debug (or SUNLIT_DEBUG), the traceback of the error being handled, above its one line: the exit
    status stays what it is without (2 for a refusal), so a script behaves the same while it is debugged."""
    if debug:
        import traceback

        traceback.print_exc()


if __name__ == "__main__":
    sys.exit(main())
