"""``biolab synth foveation``, ``biolab synth motor`` and ``biolab synth limb``: the command line of :mod:`biolab.data`."""

from __future__ import annotations

import numpy as np

from ..cli import params


def cmd_synth_foveation(args) -> None:
    from .foveation import SynthConfig, synthesize
    from .store import open_dataset

    cfg = SynthConfig(seed=args.seed, spp=args.spp, batch=args.batch, chunk=args.chunk, layout=args.layout,
                      layout_params=params(args.param), retina_seed=args.retina_seed, scene=args.scene,
                      variant=args.variant)
    try:
        synthesize(args.output, args.n, cfg, ray_address=args.ray, workers=args.workers)
    except KeyboardInterrupt:
        import sys

        print(f"biolab: {open_dataset(args.output).attrs['n']} pairs complete in {args.output}; "
              "run the same command to resume", file=sys.stderr)
        raise
    group = open_dataset(args.output)
    print(f"{args.output}: {group.attrs['n']} pairs, ONVs {tuple(group['onv'].shape[1:])} float16, "
          f"chunk {group.attrs['chunk']}")


def cmd_synth_merge(args) -> None:
    import zarr

    from ..errors import BiolabError
    from . import limb, motor, store

    layouts = {layout.format: layout for layout in (store.FOVEATION, limb.LAYOUT, motor.LAYOUT)}
    try:
        found = zarr.open_group(str(args.sources[0]), mode="r").attrs.get("format")
    except Exception:
        raise BiolabError(f"{args.sources[0]} is not a zarr dataset; give datasets of `biolab synth`") from None
    if found not in layouts:
        raise BiolabError(f"{args.sources[0]} has format {found!r}; merge takes {', '.join(layouts)}")
    out = store.merge(args.sources, args.output, layouts[found])
    print(f"{out}: {store.open_dataset(out, layout=layouts[found]).attrs['n']} rows of {len(args.sources)} datasets")


def cmd_synth_motor(args) -> None:
    import sys

    from .motor import LAYOUT, MotorSynthConfig, synthesize_motor
    from .store import open_dataset

    cfg = MotorSynthConfig(complex=args.complex, seed=args.seed, chunk=args.chunk, duration=args.duration,
                           settle=args.settle, noise=args.noise, push_share=args.push_share, omega=args.omega,
                           problem_omega=args.problem_omega, executor=args.executor)
    try:
        synthesize_motor(args.output, args.n, cfg, ray_address=args.ray, workers=args.workers)
    except KeyboardInterrupt:
        print(f"biolab: {open_dataset(args.output, layout=LAYOUT).attrs['n']} trials complete in {args.output}; "
              "run the same command to resume", file=sys.stderr)
        raise
    group = open_dataset(args.output, layout=LAYOUT)
    f = group.attrs["features"]
    print(f"{args.output}: {group.attrs['n']} {args.complex} trials of {f['steps']} steps; voluntary inputs "
          f"{f['voluntary'] - f['muscles']}, reflex inputs {f['reflex']}, {f['muscles']} muscles; chunk {group.attrs['chunk']}")


def cmd_synth_limb(args) -> None:
    import sys

    from .limb import LAYOUT, LimbSynthConfig, synthesize_limb
    from .store import open_dataset

    foveation = None if args.foveation is None else tuple(args.foveation.split(","))
    cfg = LimbSynthConfig(complex=args.complex, seed=args.seed, chunk=args.chunk, spp=args.spp, foveation=foveation,
                          saccades=args.saccades, perturb_deg=args.perturb_deg)
    try:
        synthesize_limb(args.output, args.n, cfg)
    except KeyboardInterrupt:
        print(f"biolab: {open_dataset(args.output, layout=LAYOUT).attrs['n']} samples complete in {args.output}; "
              "run the same command to resume", file=sys.stderr)
        raise
    group = open_dataset(args.output, layout=LAYOUT)
    n = int(group.attrs["n"])
    fix = np.median(np.asarray(group["fixation_error"][:n]), axis=0)
    print(f"{args.output}: {n} {args.complex} samples, ONVs {tuple(group['onv'].shape[1:])} float16, "
          f"chunk {group.attrs['chunk']}; |label| median {100 * np.median(np.linalg.norm(group['label'][:n], axis=1)):.1f} cm; "
          f"fixation error median left {fix[0]:.2f} deg, right {fix[1]:.2f} deg ({group.attrs['foveation']['mode']} foveation)")


def _ray_arguments(p) -> None:
    p.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                   help="shard chunks over Ray: alone, start Ray on this machine; or a cluster address")
    p.add_argument("--workers", type=int, help="Ray workers, one CPU each (default: the cluster's CPUs)")


def add_commands(sub) -> None:
    """Add ``synth foveation``, ``synth motor`` and ``synth limb`` to the ``biolab`` parser."""
    from .foveation import DEFAULT_CHUNK
    from .synthesis import DEFAULT_BATCH, DEFAULT_LAYOUT, DEFAULT_SCENE, DEFAULT_SPP

    synth = sub.add_parser("synth", help="synthesize training data").add_subparsers(dest="dataset", required=True)
    p = synth.add_parser("foveation", help="both eyes' ONVs of a sphere and the (dtheta, dphi) that foveate it")
    p.add_argument("--n", type=int, required=True, help="pairs in total (a rerun resumes or extends)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="the zarr dataset folder")
    p.add_argument("--seed", type=int, default=0, help="data seed (default 0): same seed, same dataset")
    p.add_argument("--spp", type=int, default=DEFAULT_SPP, help=f"samples per photoreceptor (default {DEFAULT_SPP})")
    p.add_argument("--layout", default=DEFAULT_LAYOUT, help=f"retina layout (default {DEFAULT_LAYOUT})")
    p.add_argument("--param", action="append", metavar="KEY=VALUE", help="a layout parameter (repeatable)")
    p.add_argument("--retina-seed", type=int, default=0, help="seed of both retinas (default 0)")
    p.add_argument("--batch", type=int, default=DEFAULT_BATCH,
                   help=f"views per render call, two per pair (default {DEFAULT_BATCH})")
    p.add_argument("--chunk", type=int, default=DEFAULT_CHUNK, help=f"pairs per chunk (default {DEFAULT_CHUNK})")
    p.add_argument("--scene", default=DEFAULT_SCENE, help="scene with a sphere 'target' (default foveation)")
    p.add_argument("--variant", default="rgb", help="Mitsuba variant or mode (default rgb)")
    _ray_arguments(p)
    p.set_defaults(func=cmd_synth_foveation)

    from ..control.evaluate import REACH_DURATION_S, SETTLE_S
    from ..control.head import TURN_S
    from .motor import COMPLEXES, DEFAULT_CHUNK as MOTOR_CHUNK, DEFAULTS as MOTOR, NOISE as MOTOR_NOISE

    p = synth.add_parser("motor", help="teacher reaches of one limb or head turns: DNN inputs and the teacher's "
                                       "activations")
    p.add_argument("--complex", required=True, metavar="COMPLEX",
                   help=f"{', '.join(COMPLEXES)} (the limbs reach, the neck turns the head)")
    p.add_argument("--n", type=int, required=True, help="trials in total, 500 samples each (a rerun resumes or extends)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="the zarr dataset folder")
    p.add_argument("--seed", type=int, default=0, help="data seed (default 0): same seed, same dataset")
    p.add_argument("--chunk", type=int, default=MOTOR_CHUNK, help=f"trials per chunk (default {MOTOR_CHUNK})")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help=f"seconds of each trial's minimum-jerk plan (default {REACH_DURATION_S:g} a reach, "
                        f"{TURN_S:g} a head turn; the cannon's reaches last 0.3-0.6)")
    p.add_argument("--settle", type=float, default=None, metavar="S",
                   help=f"seconds of the whole trial, plan and hold (default {SETTLE_S:g}; at least --duration)")
    p.add_argument("--noise", type=float, default=None,
                   help="largest spread of the noise added to executed activations (default "
                        + ", ".join(f"{v:g} {k}" for k, v in MOTOR_NOISE.items()) + ")")
    p.add_argument("--push-share", type=float, default=MOTOR["push_share"],
                   help=f"share of trials pushed during the hold (default {MOTOR['push_share']})")
    p.add_argument("--omega", type=float, default=None,
                   help="the teacher's task-law bandwidth in rad/s (default the complex's teacher's: 10)")
    p.add_argument("--problem-omega", type=float, default=None,
                   help="the task law (rad/s) at which the recorded static-optimisation problem is posed "
                        "(default --omega: the teacher's own)")
    p.add_argument("--executor", metavar="MODEL", default=None,
                   help="a trained voluntary or coordination DNN (OUT/voluntary/model.pt, OUT/coordination/model.pt) "
                        "drives the trials this run adds, the teacher labels them (DAgger); default: the teacher drives")
    _ray_arguments(p)
    p.set_defaults(func=cmd_synth_motor)

    from .limb import COMPLEXES as LIMBS, DEFAULTS as LIMB

    p = synth.add_parser("limb", help="both eyes' ONVs of a foveated red sphere and a limb articulated towards it, "
                                      "labelled end effector minus target (m)")
    p.add_argument("--complex", required=True, metavar="LIMB", help=", ".join(LIMBS))
    p.add_argument("--n", type=int, required=True, help="samples in total (a rerun resumes or extends)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="the zarr dataset folder")
    p.add_argument("--seed", type=int, default=0, help="data seed (default 0): same seed, same dataset")
    p.add_argument("--chunk", type=int, default=LIMB["chunk"], help=f"samples per chunk (default {LIMB['chunk']})")
    p.add_argument("--spp", type=int, default=LIMB["spp"], help=f"samples per photoreceptor (default {LIMB['spp']})")
    p.add_argument("--foveation", metavar="MODEL_LEFT,MODEL_RIGHT",
                   help="foveate with trained foveation DNNs (one may be empty: that eye turns ideally); "
                        "default: ideal foveation")
    p.add_argument("--saccades", type=int, default=LIMB["saccades"],
                   help=f"with --foveation: saccades per sample (default {LIMB['saccades']})")
    p.add_argument("--perturb-deg", type=float, default=LIMB["perturb_deg"],
                   help=f"with --foveation: largest start-gaze error, degrees (default {LIMB['perturb_deg']:g})")
    p.set_defaults(func=cmd_synth_limb)

    p = synth.add_parser("merge", help="one dataset of several of the same kind, their rows one after another "
                                       "(a DAgger aggregate: the synthetic samples and the cannon loop's frames)")
    p.add_argument("sources", nargs="+", metavar="DATA", help="datasets of one format (and complex)")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="a new folder for the merged dataset")
    p.set_defaults(func=cmd_synth_merge)
