"""``biolab eval foveation``, ``biolab eval motor`` and ``biolab eval limb``: the command line of :mod:`biolab.eval`."""

from __future__ import annotations


def cmd_eval_foveation(args) -> None:
    from ..train import load_model
    from .foveation import evaluate, markdown

    models = {}
    for path in [args.model_left, args.model_right]:
        if path is None:
            continue
        model = load_model(path)
        eye = model.meta.get("eye", "left" if not models else "right")
        if eye in models:
            from ..errors import BiolabError

            raise BiolabError(f"two models for the {eye} eye; give MODEL_LEFT then MODEL_RIGHT")
        models[eye] = model
    summary = evaluate(models, out_dir=args.output, n=args.n, seed=args.seed, saccades=args.saccades,
                       batch=args.batch, spp=args.spp, training_targets=args.training_targets, int8=args.int8)
    print(markdown(summary))
    print(f"wrote {args.output}/foveation_eval.json, .md and .png")


def _motor_models(paths) -> tuple:
    """The voluntary, reflex and coordination models (each optional, but a voluntary or a
    coordination one) among model files and ``train motor`` run folders."""
    from pathlib import Path

    from ..errors import BiolabError
    from ..train import load_model

    files = []
    for p in map(Path, paths):
        if p.is_dir():
            found = [p / part / "model.pt" for part in ("voluntary", "reflex", "coordination")]
            files += [f for f in found if f.is_file()]
            if not (found[0].is_file() or found[2].is_file()):
                raise BiolabError(f"{p} holds no voluntary/model.pt or coordination/model.pt; give a "
                                  "`biolab train motor` run folder or model files")
        else:
            files.append(p)
    models = {}
    for f in files:
        model = load_model(f)
        part = model.meta.get("eye")
        if part not in ("voluntary", "reflex", "coordination"):
            raise BiolabError(f"{f} is not a motor DNN (it was trained for {part!r})")
        if part in models:
            raise BiolabError(f"two {part} models given; give at most one of each kind")
        models[part] = model
    if "reflex" in models and "voluntary" not in models:
        raise BiolabError("no voluntary model given; the reflex DNN only adjusts the voluntary one")
    if not models:
        raise BiolabError("no motor model given; give a `biolab train motor` run folder or model files")
    return models.get("voluntary"), models.get("reflex"), models.get("coordination")


def cmd_eval_motor(args) -> None:
    from .motor import evaluate_motor, markdown, save

    voluntary, reflex, coordination = _motor_models(args.model)
    result = evaluate_motor(voluntary, reflex, coordination=coordination, complex=args.complex, n=args.n, seed=args.seed,
                            teacher=not args.no_teacher, training_targets=args.training_targets,
                            coordination_omega=args.coordination_omega, hold_s=args.hold, push=args.push)
    save(result, args.output)
    print(markdown(result))
    print(f"wrote {args.output}/motor_eval.json and .md")


def cmd_eval_limb(args) -> None:
    from ..train import load_model
    from .limb import evaluate_limb

    models = [None if p in ("-", "none") else load_model(p) for p in (args.model_left, args.model_right)]
    table = evaluate_limb(models[0], models[1], args.data, n=args.n, out_dir=args.output)
    print(table.markdown())
    print(f"wrote {args.output}/limb_eval.json, .md and .png")


def add_commands(sub) -> None:
    """Add ``eval foveation``, ``eval motor`` and ``eval limb`` to the ``biolab`` parser."""
    from .foveation import DEFAULT_N, DEFAULT_SACCADES, DEFAULT_SEED

    ev = sub.add_parser("eval", help="evaluate trained networks").add_subparsers(dest="task", required=True)
    p = ev.add_parser("foveation", help="closed-loop saccades onto unseen targets, network vs centroid baseline")
    p.add_argument("model_left", metavar="MODEL_LEFT", help="model file of one eye (biolab train foveation)")
    p.add_argument("model_right", metavar="MODEL_RIGHT", nargs="?", help="model file of the other eye")
    p.add_argument("--n", type=int, default=DEFAULT_N, help=f"targets (default {DEFAULT_N})")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED, help=f"target seed (default {DEFAULT_SEED})")
    p.add_argument("--saccades", type=int, default=DEFAULT_SACCADES)
    p.add_argument("--batch", type=int, default=256, help="views per render call (default 256)")
    p.add_argument("--spp", type=int, help="samples per photoreceptor (default: the training set's)")
    p.add_argument("--training-targets", action="store_true",
                   help="diagnostic: targets from the training ranges (training colours and sizes), new seeds")
    p.add_argument("--int8", action="store_true",
                   help="also run the networks through the control loop's int8 fast path (QuantizedVisionStack)")
    p.add_argument("-o", "--output", default="out/eval_foveation", help="output folder")
    p.set_defaults(func=cmd_eval_foveation)

    from ..control.policy import COORDINATION_OMEGA, NECK_COORDINATION_OMEGA
    from ..control.teacher import TASK_OMEGA
    from .motor import BARS, DEFAULT_N as MOTOR_N, DEFAULT_SEED as MOTOR_SEED

    p = ev.add_parser("motor", help="closed-loop reaches (head turns) to unseen targets, motor DNNs vs the teacher")
    p.add_argument("model", metavar="MODEL", nargs="+",
                   help="a `biolab train motor` run folder, or its voluntary, reflex, coordination model.pt files")
    p.add_argument("--complex", choices=tuple(BARS) + ("neck",), help="the complex (default: the models')")
    p.add_argument("--n", type=int, default=MOTOR_N, help=f"targets (default {MOTOR_N})")
    p.add_argument("--seed", type=int, default=MOTOR_SEED, help=f"target seed (default {MOTOR_SEED})")
    p.add_argument("--no-teacher", action="store_true", help="skip the teacher on the same targets")
    p.add_argument("--coordination-omega", type=float, metavar="W",
                   help="bandwidth (rad/s) of the task law the coordination DNN meets (default %g, the neck's "
                        "%g; the teachers' %g)" % (COORDINATION_OMEGA, NECK_COORDINATION_OMEGA, TASK_OMEGA))
    p.add_argument("--hold", type=float, metavar="S", help="the neck: seconds the head holds each gaze after its "
                                                          "0.5 s turn (default the bar's 10)")
    p.add_argument("--training-targets", action="store_true",
                   help="diagnostic: the first reach of each training chunk instead of unseen targets")
    p.add_argument("--push", type=float, default=0.0, metavar="N",
                   help="a limb: a force pulse of N newtons on the end effector in every hold (the reflex's test; default none)")
    p.add_argument("-o", "--output", default="out/eval_motor", help="output folder")
    p.set_defaults(func=cmd_eval_motor)

    from .limb import DEFAULT_N as LIMB_N

    p = ev.add_parser("limb", help="limb vision DNNs on unseen samples: error per axis, depth, left/right/both")
    p.add_argument("model_left", metavar="MODEL_LEFT", help="left-eye model file (biolab train limb --eye left), or - for none")
    p.add_argument("model_right", metavar="MODEL_RIGHT", help="right-eye model file of the same complex, or - for none")
    p.add_argument("data", metavar="DATA_OR_NEW_SEED",
                   help="a limb dataset made with another seed, or a new seed (samples are synthesised into OUT)")
    p.add_argument("--n", type=int, help=f"samples (default: all of DATA, or {LIMB_N} new ones)")
    p.add_argument("-o", "--output", default="out/eval_limb", help="output folder")
    p.set_defaults(func=cmd_eval_limb)
