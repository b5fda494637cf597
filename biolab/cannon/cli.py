"""``biolab run cannon``: the command line of :mod:`biolab.cannon`."""

from __future__ import annotations

#: Balls and recorded shots of ``biolab run cannon`` (and of the main job).
DEFAULT_BALLS = 10
DEFAULT_VIDEO = (0,)
#: What drives the muscles of the complexes not given a network (``--motor``): the shipped
#: voluntary and reflex DNNs (the default), or the static optimisation's teachers.
MOTOR_SOURCES = ("networks", "teachers")


def cannon_run(output, balls: int = DEFAULT_BALLS, left=None, right=None, seed: int = 0, video=DEFAULT_VIDEO,
               passive: bool = False, vision_hz: float | None = None, spp: int | None = None,
               int8: bool = True, scale: str = "default", progress: bool = True, familiar_size: bool = True,
               neck=None, limbs=(), reflexes=(), limb_vision=(), motor: str = "networks", other_run: str = "refuse",
               limb_frames=None, motor_lead: float | None = None):
    """Load (or make and cache) the foveation models, build the loop and run ``balls`` shots into ``output``.

    ``left`` and ``right`` are model files; both None: :func:`biolab.cannon.models.default_models`
    of ``scale``. ``familiar_size=False`` leaves vergence the tracker's only depth cue (the
    ablation of docs/cannon.md). ``neck``: a neck coordination or voluntary DNN's model file for the head
    controller (:class:`~biolab.cannon.loop.CannonLoop`'s ``neck``); ``limbs``: limb voluntary DNNs'
    model files, each in place of its limb's teacher (its ``limbs``); ``reflexes``: reflex DNNs' model
    files, each beside its complex's voluntary DNN (its ``reflexes``); ``limb_vision``: limb vision
    DNNs' model files (``biolab train limb``), run with the foveation networks and
    fused into the ball's tracking (its ``limb_vision``). ``motor``: ``"networks"`` (default)
    drives every complex that ``neck``, ``limbs`` and ``reflexes`` leave out by the voluntary and
    reflex DNNs that ship with the lab (:func:`~biolab.cannon.models.shipped_motor_models`; a
    complex given only a reflex gets the shipped voluntary DNN), ``"teachers"`` by the static
    optimisation's teachers. ``other_run``: :func:`~biolab.cannon.run.run_cannon`'s (``"move"``: an
    ``output`` holding a run of another configuration is kept aside, not refused). ``limb_frames``:
    a folder to record the loop's frames near each limb into as limb vision training data
    (:mod:`biolab.data.limb_frames`). ``motor_lead``: the loop's ``motor_lead_s`` (None: its
    default). Returns the :class:`~biolab.cannon.run.CannonReport`.
    """
    from ..errors import BiolabError
    from ..eval import LimbVision
    from ..train import load_model
    from ..train.model_file import trained_for
    from .loop import DEFAULTS, CannonLoop, check_models
    from .models import default_models, shipped_motor_models
    from .run import run_cannon

    if (left is None) != (right is None):
        raise BiolabError("cannon: give both --left and --right model files, or neither (the cached defaults)")
    if motor not in MOTOR_SOURCES:
        raise BiolabError(f"cannon: --motor {motor!r} is not one of {', '.join(MOTOR_SOURCES)}")
    # the motor models first: a wrong path is refused before the default eyes are made
    neck_model = None if neck is None else load_model(neck)
    limb_models = [load_model(path) for path in limbs]
    reflex_models = [load_model(path) for path in reflexes]
    if motor == "networks":
        limbs, reflexes = list(limbs), list(reflexes)
        driven = {trained_for(m)[1] for m in [neck_model, *limb_models] if m is not None}
        adjusted = driven | {trained_for(m)[1] for m in reflex_models}
        for name, (voluntary, reflex) in shipped_motor_models().items():
            if name not in driven:
                if name == "neck":
                    neck, neck_model = voluntary, load_model(voluntary)
                else:
                    limbs.append(voluntary)
                    limb_models.append(load_model(voluntary))
            if name not in adjusted:
                reflexes.append(reflex)
                reflex_models.append(load_model(reflex))
    vision = LimbVision([load_model(path) for path in limb_vision]) if limb_vision else None
    if left is None:
        left, right = default_models(scale, progress=progress)
    models = [load_model(left), load_model(right)]
    check_models(*models)
    loop = CannonLoop(*models, seed=seed, passive=passive, int8=int8, familiar_size=familiar_size,
                      vision_hz=vision_hz or DEFAULTS["vision_hz"], spp=spp or DEFAULTS["spp"], neck=neck_model,
                      limbs=limb_models, reflexes=reflex_models, limb_vision=vision,
                      motor_lead_s=DEFAULTS["motor_lead_s"] if motor_lead is None else motor_lead)
    files = (left, right, *(() if neck is None else (neck,)), *limbs, *reflexes, *limb_vision)
    return run_cannon(loop, balls, output, progress=progress, video_shots=video, models=files, other_run=other_run,
                      limb_frames=limb_frames)


def cmd_run_cannon(args) -> None:
    import sys

    from ..errors import BiolabError

    try:
        video = tuple(int(v) for v in args.video.split(",")) if args.video.strip() else ()
    except ValueError:
        raise BiolabError(f"--video {args.video!r} must be shot numbers separated by commas, e.g. 0,3") from None
    try:
        report = cannon_run(args.output, args.balls, args.left, args.right, seed=args.seed, video=video,
                            passive=args.passive, vision_hz=args.vision_hz, spp=args.spp, int8=not args.float32,
                            scale=args.scale, familiar_size=not args.no_size_cue, neck=args.neck,
                            limbs=args.limb or (), reflexes=args.reflex or (), limb_vision=args.limb_vision or (),
                            motor=args.motor, limb_frames=args.limb_frames, motor_lead=args.motor_lead)
    except KeyboardInterrupt:
        print(f"biolab: finished shots are kept in {args.output}; run the same command to resume", file=sys.stderr)
        raise
    print(repr(report))
    print(f"wrote {args.output}/metrics.json, shots.csv, frames.csv" + (", cannon.gif" if video else ""))


def add_commands(sub) -> None:
    """Add ``run cannon`` to the ``biolab`` parser."""
    from .loop import DEFAULTS
    from .models import SCALES

    run = sub.add_parser("run", help="run a sensorimotor task").add_subparsers(dest="task", required=True)
    p = run.add_parser("cannon", help="balls shot at the seated human: seen, foveated, intercepted")
    p.add_argument("-o", "--output", default="out/cannon", help="run folder (default out/cannon); a rerun resumes")
    p.add_argument("--balls", type=int, default=DEFAULT_BALLS, help=f"shots in total (default {DEFAULT_BALLS})")
    p.add_argument("--left", metavar="MODEL", help="left-eye foveation model (default: the cached defaults, "
                                                  "made on first use)")
    p.add_argument("--right", metavar="MODEL", help="right-eye foveation model")
    p.add_argument("--seed", type=int, default=0, help="run seed: shot k comes from (seed, k)")
    p.add_argument("--video", default="0", metavar="K[,K…]",
                   help="shots recorded into cannon.gif (default 0; empty: none)")
    p.add_argument("--passive", action="store_true", help="the baseline: no limb moves")
    p.add_argument("--scale", default="default", choices=tuple(SCALES),
                   help="recipe of the cached default models (tiny: seconds to make, for tests; they do not foveate)")
    p.add_argument("--vision-hz", type=float,
                   help="vision frames per second, rounded to whole 2 ms physics steps (40: every 12 steps, "
                        f"41.7 Hz; default {DEFAULTS['vision_hz']:g})")
    p.add_argument("--spp", type=int, help=f"samples per photoreceptor (default {DEFAULTS['spp']})")
    p.add_argument("--motor-lead", type=float, metavar="S",
                   help="how far ahead along its plan (s) a limb's voluntary DNN is asked to be "
                        f"(default {DEFAULTS['motor_lead_s']:g}; the teachers follow the plan now)")
    p.add_argument("--float32", action="store_true", help="float32 networks instead of the int8 fast path")
    p.add_argument("--no-size-cue", action="store_true",
                   help="no familiar-size cue: vergence is the tracker's only depth cue (the ablation)")
    p.add_argument("--neck", metavar="MODEL", help="a neck coordination DNN (coordination/model.pt of `biolab train "
                                                  "motor` on neck data) in place of the neck's static optimisation, "
                                                  "or a neck voluntary DNN (voluntary/model.pt) in place of its teacher")
    p.add_argument("--limb", metavar="MODEL", action="append",
                   help="a limb voluntary DNN (voluntary/model.pt of `biolab train motor --voluntary-objective` on a "
                        "limb's data) in place of that limb's teacher; once per limb")
    p.add_argument("--reflex", metavar="MODEL", action="append",
                   help="a reflex DNN (reflex/model.pt of `biolab train motor --voluntary-objective`) beside its "
                        "complex's voluntary DNN (--neck or --limb): its adjustment once the plan has ended; once per complex")
    p.add_argument("--motor", default="networks", choices=MOTOR_SOURCES,
                   help="what drives the complexes that --neck, --limb and --reflex leave out: the voluntary and reflex "
                        "DNNs shipped in models/motor (default) or the static optimisation's teachers")
    p.add_argument("--limb-vision", metavar="MODEL", action="append",
                   help="a limb vision DNN (model.pt of `biolab train limb`, e.g. --front luminance), run with the foveation "
                        "networks; its estimate of the ball joins the tracker; once per limb and eye")
    p.add_argument("--limb-frames", metavar="DIR", default=None,
                   help="record the loop's vision frames near each limb into DIR/<limb>/ as limb vision training data "
                        "(a DAgger round: `biolab train limb DIR/<limb> --init MODEL`); resumed with the run")
    p.set_defaults(func=cmd_run_cannon)
