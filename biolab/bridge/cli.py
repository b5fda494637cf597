"""``biolab body``: a picture of the seated body and what its two retinas see at that instant."""

from __future__ import annotations

from pathlib import Path

from ..errors import BiolabError


def _pairs(items, what: str) -> dict[str, float]:
    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        try:
            out[key] = float(value)
        except ValueError:
            sep = ""
        if not sep or not key:
            raise BiolabError(f"{what} {item!r} must look like NAME=NUMBER")
    return out


def _check_activation(activation: dict[str, float]) -> dict[str, float]:
    for part, value in activation.items():
        if not 0 <= value <= 1:
            raise BiolabError(f"--activation {part}={value:g}: an activation lies in [0, 1]")
    return activation


def pose_body(body, pose: dict[str, float], activation: dict[str, float]) -> None:
    """Set hinge joints to angles in degrees and each named part's muscles to an activation, then ``mj_forward``.

    Parameters
    ----------
    body:
        A :class:`biolab.body.Body` (``model``, ``data``, ``geom_parts``).
    pose:
        Joint name → angle in degrees (hinge joints) or metres (slide joints).
    activation:
        Part name (e.g. ``"left_arm"``) → activation in [0, 1] of every stateful actuator of it.
    """
    import mujoco
    import numpy as np

    from .picture import actuator_parts

    model, data = body.model, body.data
    for name, value in pose.items():
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            raise BiolabError(f"--pose: the body has no joint {name!r} (e.g. "
                              f"{', '.join(model.joint(i).name for i in range(min(model.njnt, 5)))}, …)")
        kind = int(model.jnt_type[j])
        if kind not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            raise BiolabError(f"--pose: joint {name!r} is not a hinge or slide joint")
        data.qpos[model.jnt_qposadr[j]] = np.radians(value) if kind == int(mujoco.mjtJoint.mjJNT_HINGE) else value
    parts = np.asarray(actuator_parts(model, body.geom_parts), dtype=object)
    for part, value in _check_activation(activation).items():
        chosen = np.flatnonzero((parts == part) & (model.actuator_actadr >= 0))
        if not chosen.size:
            raise BiolabError(f"--activation: no muscle of part {part!r}; parts with muscles: "
                              f"{', '.join(sorted(set(parts[model.actuator_actadr >= 0]) - {'world'}))}")
        data.act[model.actuator_actadr[chosen] + model.actuator_actnum[chosen] - 1] = value
    mujoco.mj_forward(model, data)


def body_figure(pose: dict[str, float] | None = None, activation: dict[str, float] | None = None,
                retina_spp: int = 16, size: tuple[int, int] = (640, 480), view_spp: int = 32, seed: int = 0):
    """The seated body in a pose, and both retinas' response maps of the same instant.

    Parameters
    ----------
    pose, activation:
        As :func:`pose_body` (joint angles in degrees; part activations in [0, 1]).
    retina_spp, size, view_spp, seed:
        Samples per photoreceptor, external view size (pixels) and samples per pixel, seed.

    Returns
    -------
    figure, scene, eyes
        The matplotlib figure (:func:`biolab.bridge.picture.plot_body`), the
        :class:`~biolab.bridge.BodyScene` and the body's two eyes.
    """
    from ..body import build_body
    from . import BodyScene
    from .picture import plot_body

    body = build_body()
    pose_body(body, pose or {}, _check_activation(activation or {}))
    scene = BodyScene(body.model, body.data, body.geom_parts)
    eyes = body.eyes()
    # The bones the retinas see take their part's mean muscle activation (plot_body) first.
    fig = plot_body(scene, eyes, retina_spp=retina_spp, size=size, spp=view_spp, seed=seed)
    return fig, scene, eyes


def cmd_body(args) -> None:
    from ..backend import use_variant
    from ..cli import floats
    from ..viz import save_png

    if not args.png:
        raise BiolabError("biolab body: give --png FILE (the picture to write), or a subcommand (biolab body --help)")
    use_variant(args.variant)
    size = tuple(int(v) for v in floats(args.size, 2, "--size"))
    fig, scene, eyes = body_figure(_pairs(args.pose, "--pose"), _pairs(args.activation, "--activation"),
                                   retina_spp=args.spp, size=size, view_spp=args.view_spp, seed=args.seed)
    png = save_png(fig, args.png)
    msg = f"{scene!r}\nwrote {png}"
    if args.onv:
        onv = scene.render(eyes, spp=args.spp, seed=args.seed)
        written = [onv.save(Path(args.onv).with_name(f"{Path(args.onv).stem}_{side}.npz"), view=k)
                   for k, side in enumerate(onv.eyes)]
        msg += " and " + ", ".join(map(str, written))
    print(msg)


def add_commands(sub) -> None:
    """Add ``biolab body`` to the ``biolab`` command's subparsers."""
    p = sub.add_parser("body", help="picture the body (muscles by activation) beside both retinas' response maps")
    p.add_argument("--png", metavar="FILE", help="the picture to write (required without a subcommand)")
    p.add_argument("--pose", action="append", metavar="JOINT=DEG",
                   help="a joint angle in degrees, e.g. shoulder_elv_l=90 (repeatable)")
    p.add_argument("--activation", action="append", metavar="PART=A",
                   help="activation in [0, 1] of a part's muscles, e.g. left_arm=0.8 (repeatable)")
    p.add_argument("--spp", type=int, default=16, help="samples per photoreceptor (default 16)")
    p.add_argument("--view-spp", type=int, default=32, help="samples per pixel of the external view (default 32)")
    p.add_argument("--size", default="640,480", metavar="W,H", help="external view in pixels (default 640,480)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variant", help="Mitsuba variant or mode (default rgb)")
    p.add_argument("--onv", metavar="OUT.npz", help="also write both ONVs (OUT_left.npz, OUT_right.npz)")
    p.set_defaults(func=cmd_body)
