"""``biolab train foveation``, ``biolab train limb``, ``biolab train motor`` and ``biolab experiments`` (the paper's Section 7)."""

from __future__ import annotations

from .config import (COORDINATION_DEFAULTS, COORDINATION_LOSSES, DEFAULTS, LR_SCHEDULES, RECIPES, SCALE_NAMES,
                     SWEEP_NAMES, TASK_RECIPES)


def _net(args) -> dict | None:
    from ..cli import params

    net = params(args.net)
    if "hidden" in net:
        net["hidden"] = [int(h) for h in str(net["hidden"]).split("-")]
    return net or None


def _coordination_options(args) -> dict | None:
    options = {k: v for k, v in (("paced", args.paced or None), ("task_weight", args.task_weight),
                                 ("loss", args.loss)) if v is not None}
    return options or None


def cmd_train_motor(args) -> None:
    from .motor import fit_motor

    paths = fit_motor(args.data, args.output, reflex=not args.no_reflex, voluntary=not args.coordination_only,
                      coordination=args.coordination or args.coordination_only,
                      coordination_options=_coordination_options(args), voluntary_objective=args.voluntary_objective,
                      net=_net(args), epochs=args.epochs,
                      batch=args.batch, lr=args.lr, lr_decay=args.lr_decay, lr_schedule=args.lr_schedule,
                      seed=args.seed, patience=args.patience, device=args.device, resume=args.resume)
    for part, path in paths.items():
        print(f"{part}: {path}")


#: ``biolab train TASK``: the dataset format each vision task trains on, and the command that makes one.
VISION_TASKS = {"foveation": ("biolab.foveation/1", "biolab synth foveation --n N -o DIR"),
                "limb": ("biolab.limb/1", "biolab synth limb --complex left_arm --n N -o DIR")}


def cmd_train(args) -> None:
    from pathlib import Path

    from ..errors import BiolabError
    from .motor import open_training_data
    from .trainer import fit

    fmt, make = VISION_TASKS[args.task]
    if not Path(args.data).is_dir():
        raise BiolabError(f"no dataset at {args.data}; make one with `{make}`")
    found = open_training_data(args.data, args.eye).attrs.get("format")
    if found != fmt:
        raise BiolabError(f"{args.data} is a {found} dataset, not {fmt}; make one with `{make}`")
    path = fit(args.data, args.output, eye=args.eye, net=_net(args), lr_schedule=args.lr_schedule,
               device=args.device, resume=args.resume, procs=args.procs, front=args.front, init_model=args.init,
               **_recipe(args))
    print(f"best model: {path}")


#: The options a recipe may set, each a ``fit`` keyword and a ``biolab train`` flag.
_RECIPE_OPTIONS = ("epochs", "batch", "lr", "lr_decay", "patience", "seed", "label_knee")


def _recipe(args) -> dict:
    """``fit``'s keywords from the task's recipe and the flags given, which win. A warm start
    (``--init``) brings its model's knee, so the recipe's is not applied to it."""
    recipe = dict(RECIPES[args.recipe])
    if args.init:
        recipe.pop("label_knee", None)
    given = {k: getattr(args, k) for k in _RECIPE_OPTIONS if getattr(args, k) is not None}
    return {**recipe, **given}


def _default(task: str, option: str) -> str:
    """The help text's default of ``option``: one value, or one per recipe where the task's differ."""
    values = {name: RECIPES[name].get(option, DEFAULTS.get(option, 0.0)) for name in TASK_RECIPES[task]}
    if len(set(values.values())) == 1:
        return f"default {next(iter(values.values()))}"
    return "default " + ", ".join(f"{v} with --recipe {k}" for k, v in values.items())


def _vision_task(tasks, name: str, help: str, synth: str) -> None:
    t = tasks.add_parser(name, help=help)
    t.add_argument("data", metavar="DATA", help=f"dataset folder written by `{synth}`")
    t.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="run folder: checkpoint.pt, model.pt (best), log.csv, val_mse.png")
    t.add_argument("--eye", choices=("left", "right"), default="left")
    recipes = TASK_RECIPES[name]
    if len(recipes) > 1:
        t.add_argument("--recipe", choices=recipes, default=recipes[0],
                       help="lab: the measured recipe that meets the foveation bar ("
                            + ", ".join(f"--{k.replace('_', '-')} {v}" for k, v in RECIPES["lab"].items())
                            + "); paper: the paper's (plain MSE, Adam reading B, early stopping); flags given "
                            f"override it (default {recipes[0]})")
    else:
        t.set_defaults(recipe=recipes[0])
    d = lambda option: _default(name, option)
    t.add_argument("--epochs", type=int, help=f"most epochs; early stopping may end sooner ({d('epochs')})")
    t.add_argument("--batch", type=int, help=f"global batch size ({d('batch')})")
    t.add_argument("--lr", type=float, help=f"Adam step size ({d('lr')})")
    t.add_argument("--lr-decay", type=float,
                   help=f"Keras-style inverse-time decay per update, lr/(1+decay·t), 0: constant ({d('lr_decay')})")
    t.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="inverse_time",
                   help="step-size schedule: inverse_time (with --lr-decay; default) or cosine to 0 over --epochs")
    t.add_argument("--patience", type=int,
                   help=f"epochs without non-negligible improvement before stopping ({d('patience')})")
    t.add_argument("--net", action="append", metavar="KEY=VALUE",
                   help="network option: hidden=1000-500-250-100-50-25, activation=relu, init=he_normal")
    t.add_argument("--front", default="raw", metavar="NAME",
                   help="fixed stage before the network: raw ONV (the paper's), red_on, the "
                        "red-ON opponent channel (the cannon's red ball), or luminance (achromatic)")
    t.add_argument("--label-knee", type=float, metavar="K",
                   help=f"learn labels compressed as K·asinh(y/K), precise near 0; 0: plain MSE ({d('label_knee')}; "
                        "with --init the model's own)")
    t.add_argument("--device", default="cpu", help="torch device: cpu, cuda, cuda:1, …")
    t.add_argument("--procs", type=int, default=1, help="local data-parallel processes (DDP, gloo on CPU)")
    t.add_argument("--seed", type=int, help=f"seed of the split, order and initialisation ({d('seed')})")
    t.add_argument("--resume", action="store_true", help="continue the run in OUT from its last epoch")
    t.add_argument("--init", metavar="MODEL", default=None,
                   help="start from this model file's weights, scaling and architecture (fine-tuning, a DAgger "
                        "round); it is epoch 0, so the result is never worse on this data's validation split")
    t.set_defaults(func=cmd_train)


def add_commands(sub) -> None:
    """Add ``train`` and ``experiments`` to the ``biolab`` command's subparsers."""
    p = sub.add_parser("train", help="train a vision DNN (Adam, MSE, early stopping; resumable)")
    tasks = p.add_subparsers(dest="task", required=True)
    _vision_task(tasks, "foveation", "train a foveation DNN: ONV → (Δθ, Δφ) in degrees", "biolab synth foveation")
    _vision_task(tasks, "limb", "train a limb vision DNN: one eye's ONV → (Δx, Δy, Δz) end effector minus target, m",
                 "biolab synth limb")

    t = tasks.add_parser("motor", help="train a limb's voluntary DNN, then its reflex DNN on the residual")
    t.add_argument("data", metavar="DATA", help="dataset folder written by `biolab synth motor`")
    t.add_argument("-o", "--output", required=True, metavar="OUT",
                   help="run folder: OUT/voluntary, OUT/reflex (OUT/coordination), each with model.pt (best), log.csv, …")
    t.add_argument("--epochs", type=int, default=DEFAULTS["epochs"], help="most epochs per network")
    t.add_argument("--batch", type=int, default=DEFAULTS["batch"], help="batch size")
    t.add_argument("--lr", type=float, default=DEFAULTS["lr"], help="Adam step size")
    t.add_argument("--lr-decay", type=float, default=DEFAULTS["lr_decay"], help="inverse-time decay per update")
    t.add_argument("--lr-schedule", choices=LR_SCHEDULES, default="inverse_time",
                   help="step-size schedule: inverse_time (with --lr-decay; default) or cosine to 0 over --epochs")
    t.add_argument("--patience", type=int, default=DEFAULTS["patience"], help="early-stopping patience (epochs)")
    t.add_argument("--net", action="append", metavar="KEY=VALUE",
                   help="network option for both: hidden=300-300-300, activation=relu, init=he_normal")
    t.add_argument("--no-reflex", action="store_true", help="train the voluntary DNN only")
    t.add_argument("--voluntary-objective", action="store_true",
                   help="train the voluntary DNN on the static optimisation's objective (as the coordination DNN, "
                        "from the plan and the state alone) instead of imitating the teacher's activations, "
                        "and its reflex on the same objective (the activations both give while holding)")
    t.add_argument("--coordination", action="store_true",
                   help="also train the coordination DNN (OUT/coordination): (q, q̇, torque) → activations, "
                        "on the static optimisation's objective")
    t.add_argument("--coordination-only", action="store_true", help="train the coordination DNN alone")
    t.add_argument("--paced", action="store_true",
                   help="a paced coordination DNN: it also reads the current activations and gives the next "
                        "step's, within what activation dynamics reach in one step")
    t.add_argument("--task-weight", type=float, default=None, metavar="BETA",
                   help="weight of the effector's share of the torque residual in the coordination DNN's "
                        "objective (default %s)" % COORDINATION_DEFAULTS["task_weight"])
    t.add_argument("--loss", choices=COORDINATION_LOSSES, default=None,
                   help="what each step adds to the coordination DNN's loss: its objective relative to the "
                        "tone's, or the log of that (default %s)" % COORDINATION_DEFAULTS["loss"])
    t.add_argument("--device", default="cpu", help="torch device: cpu, cuda, …")
    t.add_argument("--seed", type=int, default=DEFAULTS["seed"])
    t.add_argument("--resume", action="store_true", help="continue the runs in OUT")
    t.set_defaults(func=cmd_train_motor)

    e = sub.add_parser("experiments", help="the paper's Section 7 sweeps: figures and a findings table")
    e.add_argument("data", metavar="DATA", help="foveation dataset (`biolab synth foveation`)")
    e.add_argument("-o", "--output", required=True, metavar="OUT", help="study folder (rerun to resume)")
    e.add_argument("--sweep", default="all", choices=(*SWEEP_NAMES, "all"), help="which sweep (default all)")
    e.add_argument("--scale", default="reduced", choices=SCALE_NAMES,
                   help="tiny (tests), reduced (2 cores, < 1 h for all), full (the paper's)")
    e.add_argument("--workers", type=int, default=2, help="configurations trained side by side")
    e.add_argument("--device", default="cpu")
    e.add_argument("--seed", type=int, default=DEFAULTS["seed"])
    e.add_argument("--report", action="store_true",
                   help="train nothing: figures and table of the runs so far (a study in progress)")
    e.set_defaults(func=cmd_experiments)


def cmd_experiments(args) -> None:
    from .experiments import run_study

    results = run_study(args.data, args.output, sweeps=args.sweep, scale=args.scale, seed=args.seed,
                        device=args.device, workers=args.workers, train=not args.report)
    from pathlib import Path

    print((Path(args.output) / "findings.md").read_text())
    print(f"{sum(len(v) for v in results['sweeps'].values())} runs in {results['wall_s'] / 60:.1f} min; "
          f"figures and results.json in {args.output}")
