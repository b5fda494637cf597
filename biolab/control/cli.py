"""``biolab body head-turn``: the head turned to random gaze directions by the neck muscles."""

from __future__ import annotations

from pathlib import Path


def cmd_head_turn(args) -> None:
    import json

    from ..body import build_body
    from ..errors import check_range
    from ..viz import save_png
    from .head_trials import head_turn_trials

    check_range("head-turn", "--neck-muscles", args.neck_muscles, 72, 216, integer=True)
    body = build_body(neck_muscles=args.neck_muscles)
    report = head_turn_trials(body, n=args.trials, seed=args.seed, hold_s=args.hold, yaw_range=args.yaw,
                              pitch_range=args.pitch, every=args.every, progress=True)
    written = []
    if args.png:
        written.append(save_png(report.figure(), args.png))
    if args.json:
        path = Path(args.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps({**report.summary(), "seed": args.seed, "neck_muscles": args.neck_muscles,
                                    "yaw_deg": report.yaw, "pitch_deg": report.pitch,
                                    "error_turn_deg": report.error_turn, "error_hold_max_deg": report.error_hold_max,
                                    "error_final_deg": report.error_final, "effort": report.effort}, indent=2))
        written.append(path)
    print(repr(report) + (f"\nwrote {', '.join(map(str, written))}" if written else ""))


def add_commands(sub) -> None:
    """Add ``biolab body head-turn`` under ``biolab body`` (:mod:`biolab.bridge.cli`, added before)."""
    from ..cli import subcommands
    from .head import PITCH_RANGE_DEG, YAW_RANGE_DEG
    from .head_trials import HOLD_S

    body = sub.choices.get("body")
    if body is None:
        raise RuntimeError("biolab.control.cli must be added after biolab.bridge.cli (biolab body)")
    p = subcommands(body, "body_command").add_parser(
        "head-turn", help="turn the head to random gaze directions (yaw ±40°, pitch ±20°) with the neck "
                          "muscles and hold each: errors, drift, effort")
    p.add_argument("--trials", type=int, default=20, help="random gaze directions (default 20)")
    p.add_argument("--seed", type=int, default=0, help="seed of the gaze directions (default 0)")
    p.add_argument("--hold", type=float, default=HOLD_S, help=f"seconds held after the 0.5 s turn (default {HOLD_S:g})")
    p.add_argument("--yaw", type=float, default=YAW_RANGE_DEG,
                   help=f"targets' yaw drawn in ±YAW degrees (default and at most {YAW_RANGE_DEG:g})")
    p.add_argument("--pitch", type=float, default=PITCH_RANGE_DEG,
                   help=f"targets' pitch drawn in ±PITCH degrees (default and at most {PITCH_RANGE_DEG:g})")
    p.add_argument("--every", type=int, default=1, help="control steps per static optimisation (default 1)")
    p.add_argument("--neck-muscles", type=int, default=72, help="72, 144 or 216 (default 72)")
    p.add_argument("--png", metavar="FILE", help="write the error curves and targets")
    p.add_argument("--json", metavar="FILE", help="write the summary and every trial's figures")
    p.set_defaults(func=cmd_head_turn)
