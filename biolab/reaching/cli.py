"""``biolab body reach``: a reach (arm) or kick (leg) by the teacher, pictured like the paper's Fig. 8."""

from __future__ import annotations

from pathlib import Path

from ..errors import BiolabError


def cmd_reach(args) -> None:
    import json

    from ..backend import use_variant
    from ..body import build_body
    from ..cli import floats
    from ..viz import save_png
    from .episode import reach_episodes
    from .plots import ReachErrors
    from .sequence import ReachSequence

    use_variant(args.variant)
    size = tuple(int(v) for v in floats(args.size, 2, "--size"))
    try:
        frame_times = tuple(float(v) for v in args.frames.split(","))
    except ValueError:
        raise BiolabError(f"--frames {args.frames!r} must be comma-separated times in seconds") from None
    body = build_body()
    # Trial 0 is the pictured one; the others only add to the error plots.
    episodes, report = reach_episodes(body, args.group, n=args.trials, seed=args.seed, frame_times=frame_times,
                                      progress=args.trials > 1)
    sequence = ReachSequence.render(body, episodes[0], size=size, spp=args.view_spp, retina_spp=args.spp,
                                    retinas=not args.no_retinas, seed=args.seed)
    written = [save_png(sequence.figure(), args.png)]
    errors = ReachErrors(episodes, report)
    if args.errors:
        written.append(save_png(errors.figure(), args.errors))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({**report.summary(), "seed": args.seed, "final_error_m": report.final_error,
                                    "distance_m": report.distance}, indent=2))
        written.append(path)
    print(f"{episodes[0]!r}\n{json.dumps(report.summary())}\nwrote {', '.join(map(str, written))}")


def add_commands(sub) -> None:
    """Add ``biolab body reach`` under ``biolab body`` (:mod:`biolab.bridge.cli`, added before)."""
    from ..cli import subcommands
    from .episode import COMPLEXES

    body = sub.choices.get("body")
    if body is None:
        raise RuntimeError("biolab.reaching.cli must be added after biolab.bridge.cli (biolab body)")
    p = subcommands(body, "body_command").add_parser(
        "reach", help="a reach (arm) or kick (leg) to a target sphere, driven by the teacher: frames "
                      "(muscles by activation, both retinas) and error plots")
    p.add_argument("--group", choices=COMPLEXES, default="left_arm",
                   help="the complex: left_arm/right_arm reach, left_leg/right_leg kick (default left_arm)")
    p.add_argument("--png", required=True, metavar="FILE", help="the frames' picture to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the start posture and target (reach_trials' draws)")
    p.add_argument("--frames", default="0,0.3,0.6,1", metavar="T,T,...",
                   help="instants of the frames, seconds (default 0,0.3,0.6,1; the episode lasts 1 s)")
    p.add_argument("--trials", type=int, default=1,
                   help="random reaches for the error plots, the pictured one first (default 1)")
    p.add_argument("--errors", metavar="FILE", help="also write the error plots (distance against time, histogram)")
    p.add_argument("--json", metavar="FILE", help="also write the trials' report (reach_trials' summary) as JSON")
    p.add_argument("--spp", type=int, default=4, help="samples per photoreceptor (default 4)")
    p.add_argument("--no-retinas", action="store_true", help="external views only")
    p.add_argument("--view-spp", type=int, default=16, help="samples per pixel of the external views (default 16)")
    p.add_argument("--size", default="360,270", metavar="W,H", help="each external view in pixels (default 360,270)")
    p.add_argument("--variant", help="Mitsuba variant or mode (default rgb)")
    p.set_defaults(func=cmd_reach)
