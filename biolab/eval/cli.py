"""``biolab eval foveation``: the command line of :mod:`biolab.eval`."""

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


def add_commands(sub) -> None:
    """Add ``eval foveation`` to the ``biolab`` parser."""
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
