"""The ``biolab`` command line; every subcommand calls the same public API as the notebooks.

Errors from bad input print one line, ``biolab: error: …``, and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .errors import BiolabError

# Each concept's package adds its own subcommands through ``add_commands(subparsers)``; its
# command functions import their heavy dependencies lazily, so ``biolab --help`` stays fast.
_COMMAND_MODULES: tuple[str, ...] = (
    "biolab.data.cli",
    "biolab.train.cli",
    "biolab.eval.cli",
    "biolab.bridge.cli",
    "biolab.reaching.cli",
    "biolab.control.cli",
    "biolab.cannon.cli",
)


def floats(text: str, count: int, what: str) -> tuple[float, ...]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != count:
        raise BiolabError(f"{what} {text!r} must be {count} comma-separated numbers")
    return values


def subcommands(parser: argparse.ArgumentParser, dest: str) -> argparse._SubParsersAction:
    """The subcommands of ``parser`` (made on first use, optional), so a package can add its
    commands under another package's (``biolab body reach`` under ``biolab body``)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action
    return parser.add_subparsers(dest=dest, metavar="COMMAND")


def params(pairs: list[str]) -> dict:
    """KEY=VALUE pairs to a dict, numbers converted (ints stay ints)."""
    out = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise BiolabError(f"--param {pair!r} must look like KEY=VALUE")
        for convert in (int, float):
            try:
                out[key] = convert(value)
                break
            except ValueError:
                continue
        else:
            out[key] = value
    return out


def _layout_params(args) -> dict:
    out = params(args.param)
    if getattr(args, "n", None) is not None:
        from .retina import layouts

        if "n" not in layouts.parameters(args.layout):
            raise BiolabError(f"layout {args.layout!r} has no count parameter n; its parameters: "
                              f"{', '.join(layouts.parameters(args.layout))} (set them with --param KEY=VALUE)")
        out["n"] = args.n
    return out


def cmd_layout(args) -> None:
    from .retina import make_layout
    from .viz import plot_layouts, save_png

    params = _layout_params(args)
    both = {eye: make_layout(args.layout, seed=args.seed, eye=eye, **params) for eye in ("left", "right")}
    out = Path(args.output or f"{args.layout}_{args.eye}.csv")
    both[args.eye].save(out)
    png = Path(args.png or out.with_suffix(".png"))
    save_png(plot_layouts(both["left"], both["right"]), png)
    print(f"{both[args.eye]!r}\nwrote {out} and {png}")


def _optics_params(args) -> dict:
    from .optics import make_optics, optics

    out = params(args.optics_param)
    for key in ("pupil_mm", "accommodation"):
        value = getattr(args, key)
        if value is not None:
            if key not in optics.parameters(args.optics):
                raise BiolabError(f"optics {args.optics!r} has no {key} (--{key.replace('_', '-')}); "
                                  f"its parameters: {', '.join(optics.parameters(args.optics)) or 'none'}")
            out[key] = value
    make_optics(args.optics, **out)  # refuse bad names and values before loading the scene
    return out


def cmd_onv(args) -> None:
    from .eye import INTERPUPILLARY_M, Eye
    from .render import render_onv

    position = (floats(args.position, 3, "--position") if args.position else
                (INTERPUPILLARY_M / 2 * (1 if args.eye == "left" else -1), 0.0, 0.0))
    theta, phi = floats(args.gaze, 2, "--gaze") if args.gaze else (0.0, 0.0)
    eye = Eye(side=args.eye, position=position, theta=theta, phi=phi, layout=args.layout,
              layout_params=params(args.param), seed=args.seed, optics=args.optics,
              optics_params=_optics_params(args))
    result = render_onv(args.scene, [eye], spp=args.spp, seed=args.seed, variant=args.variant)
    # The optics' own parameters travel with the ONV (npz keys optics_<name>).
    result.meta.update({f"optics_{k}": v for k, v in eye.optics_params.items()})
    written = result.save(args.output)
    msg = f"{result!r}\nwrote {written}"
    if args.png:
        from .viz import save_png

        save_png(result.figure(), args.png)
        msg += f" and {args.png}"
    print(msg)


def cmd_demo(args) -> None:
    from .demo import run_demo

    run_demo(args.output, spp=args.spp, seed=args.seed, balls=args.balls, scale=args.scale, motor=args.motor)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="biolab", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("layout", help="write a retina layout's positions and draw both retinas")
    p.add_argument("layout", metavar="NAME", help="layout name (see biolab.available_layouts())")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eye", choices=("left", "right"), default="left", help="eye whose positions are written")
    p.add_argument("--n", type=int, help="number of photoreceptors, for layouts with a count parameter n")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="a layout parameter (repeatable)")
    p.add_argument("-o", "--output", help="positions file, .csv or .npy (default NAME_EYE.csv)")
    p.add_argument("--png", help="picture of the left and right retinas (default: the output with .png)")
    p.set_defaults(func=cmd_layout)

    p = sub.add_parser("onv", help="render one eye's ONV of a scene to an npz file")
    p.add_argument("scene", metavar="SCENE.xml", help="Mitsuba XML file or a bundled scene name")
    p.add_argument("--layout", default="noisy_log_polar")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="a layout parameter (repeatable)")
    p.add_argument("--eye", choices=("left", "right"), default="left")
    p.add_argument("--position", metavar="X,Y,Z", help="eye centre in metres (default ±31.5 mm on x)")
    p.add_argument("--gaze", metavar="THETA,PHI", help="gaze angles in degrees (default 0,0)")
    p.add_argument("--optics", default="pinhole", metavar="NAME",
                   help="eye optics: pinhole (default), thin_lens, navarro, le_grand, arizona")
    p.add_argument("--pupil-mm", dest="pupil_mm", type=float, metavar="D",
                   help="pupil (entrance) diameter in mm, for optics with a finite pupil")
    p.add_argument("--accommodation", type=float, metavar="DIOPTERS",
                   help="accommodation in diopters (thin_lens: 1/focus distance in m)")
    p.add_argument("--optics-param", dest="optics_param", action="append", metavar="KEY=VALUE",
                   help="another optics parameter, e.g. dispersion=0 (repeatable)")
    p.add_argument("--spp", type=int, default=16, help="samples per photoreceptor (default 16)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", help="Mitsuba variant or mode: rgb, spectral, llvm_ad_rgb, … (default rgb)")
    p.add_argument("-o", "--output", required=True, metavar="OUT.npz")
    p.add_argument("--png", metavar="FILE", help="also draw the retinal response map")
    p.set_defaults(func=cmd_onv)

    p = sub.add_parser("demo", help="the main job: the retinas, the bundled scenes, the body, and the cannon")
    p.add_argument("-o", "--output", default="out", help="output folder (default out/)")
    p.add_argument("--spp", type=int, default=16)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--balls", type=int, default=10, help="cannon shots (default 10; 0: no cannon)")
    from .cannon.cli import MOTOR_SOURCES
    from .cannon.models import SCALES

    p.add_argument("--scale", default="default", choices=tuple(SCALES),
                   help="recipe of the cannon's cached networks (default: made on the first run, ~15 min)")
    p.add_argument("--motor", default="networks", choices=MOTOR_SOURCES,
                   help="the cannon's muscles: the shipped motor DNNs (default) or the static optimisation's teachers")
    p.set_defaults(func=cmd_demo)

    import importlib

    for name in _COMMAND_MODULES:
        importlib.import_module(name).add_commands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``biolab`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except BiolabError as exc:
        print(f"biolab: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:  # unwritable output folders and the like
        print(f"biolab: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("biolab: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
