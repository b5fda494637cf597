"""Pictures of the body scene: an external view with muscles coloured by activation (the
paper's Fig. 8) beside both retinas' response maps of the same instant (Figs. 6-7).

The external view is a Mitsuba ``perspective`` camera on a scene made for the picture from the
bridge's own posed geometry (the same triangles the retinas see), plus every muscle drawn as a
tube along its MuJoCo tendon path (``data.wrap_xpos``, as MuJoCo's own viewer draws tendons),
coloured by its muscle group and as bright as its activation (:func:`~.colors.brightness`).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import BiolabError, check_range
from .colors import PROPS, brightness, part_color

#: Defaults of the pictures, in one place.
PICTURE = dict(size=(640, 480), spp=32, fov=40.0, distance=3.0, elevation=15.0, azimuth=35.0,
               muscle_radius=0.004, bone=(0.85, 0.82, 0.74))


def actuator_parts(model, geom_parts: Sequence[str]) -> list[str]:
    """The part each actuator belongs to: that of the body its joint or tendon insertion moves.

    A body's part is the most common part of its geoms; a body without geoms takes its
    parent's. A tendon's insertion is the body of the last site on its path.

    Parameters
    ----------
    model:
        ``mujoco.MjModel``.
    geom_parts:
        (ngeom,) part of each geom.

    Returns
    -------
    list of str
        (nu,) part names (``"world"`` where nothing tells).
    """
    import mujoco

    body_part = ["world"] * model.nbody
    for b in range(1, model.nbody):
        names = [geom_parts[g] for g in np.flatnonzero(model.geom_bodyid == b)]
        body_part[b] = max(set(names), key=names.count) if names else body_part[model.body_parentid[b]]
    out = []
    for a in range(model.nu):
        kind, target = int(model.actuator_trntype[a]), int(model.actuator_trnid[a, 0])
        if kind == int(mujoco.mjtTrn.mjTRN_TENDON):
            adr, num = model.tendon_adr[target], model.tendon_num[target]
            sites = [model.wrap_objid[w] for w in range(adr, adr + num)
                     if model.wrap_type[w] == int(mujoco.mjtWrap.mjWRAP_SITE)]
            out.append(body_part[model.site_bodyid[sites[-1]]] if sites else "world")
        elif kind in (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT)):
            out.append(body_part[model.jnt_bodyid[target]])
        else:
            out.append("world")
    return out


def activations(model, data) -> np.ndarray:
    """(nu,) each actuator's activation: its activation state, or its control clipped to [0, 1]."""
    adr = model.actuator_actadr
    act = np.clip(np.asarray(data.ctrl, float), 0.0, 1.0)
    stateful = adr >= 0
    # A stateful actuator's last activation variable is its activation (MuJoCo's actlast).
    act[stateful] = data.act[adr[stateful] + model.actuator_actnum[stateful] - 1]
    return act


def part_activations(model, data, parts: Sequence[str]) -> dict[str, float]:
    """Mean activation of each part's muscles (stateful actuators; servos are left out).

    Parameters
    ----------
    model, data:
        The MuJoCo model and state.
    parts:
        (nu,) the part of each actuator (:func:`actuator_parts`).
    """
    parts = np.asarray(list(parts), dtype=object)
    act = activations(model, data)
    muscle = model.actuator_actadr >= 0
    return {p: float(act[muscle & (parts == p)].mean())
            for p in sorted(set(parts[muscle])) if p != "world"}


def colour_by_activation(scene) -> None:
    """Colour the scene's parts (what the retinas see) by the mean activation of each part's muscles now."""
    if scene.model.nu:
        scene.set_activation(part_activations(scene.model, scene.data, actuator_parts(scene.model, scene.parts)))


def muscle_tubes(model, data, parts: Sequence[str], act=None, radius: float = PICTURE["muscle_radius"],
                 segments: int = 8):
    """Triangles of every tendon-driven actuator's current path, as open tubes.

    Parameters
    ----------
    model, data:
        The MuJoCo model and its state after ``mj_forward`` (tendon paths computed).
    parts:
        (nu,) the part of each actuator (:func:`actuator_parts`), for the colour.
    act:
        (nu,) activations for the brightness (default :func:`activations`).
    radius:
        Tube radius in metres (at least MuJoCo's ``tendon_width``).
    segments:
        Sides of each tube.

    Returns
    -------
    (vertices (V, 3), faces (F, 3), colors (V, 3))
        World-space triangles and linear RGB vertex colours; empty arrays for a model without
        tendon-driven actuators.
    """
    import mujoco

    act = activations(model, data) if act is None else np.asarray(act, float)
    wrap_obj = np.asarray(data.wrap_obj).ravel()
    wrap_xpos = np.asarray(data.wrap_xpos).reshape(-1, 3)
    a_list, b_list, colors, widths = [], [], [], []
    for a in np.flatnonzero(model.actuator_trntype == int(mujoco.mjtTrn.mjTRN_TENDON)):
        t = model.actuator_trnid[a, 0]
        adr, num = data.ten_wrapadr[t], data.ten_wrapnum[t]
        for j in range(adr, adr + num - 1):
            # As MuJoCo's viewer: a pulley (-2) separates the branches of a tendon.
            if wrap_obj[j] != -2 and wrap_obj[j + 1] != -2:
                a_list.append(wrap_xpos[j])
                b_list.append(wrap_xpos[j + 1])
                colors.append(np.asarray(part_color(parts[a])) * brightness(act[a]))
                widths.append(max(radius, float(model.tendon_width[t])))
    if not a_list:
        return np.zeros((0, 3)), np.zeros((0, 3), np.uint32), np.zeros((0, 3))
    p0, p1 = np.array(a_list), np.array(b_list)
    axis = p1 - p0
    length = np.linalg.norm(axis, axis=1)
    keep = length > 1e-9  # a tendon may pass a site twice at the same place
    p0, p1, axis, length = p0[keep], p1[keep], axis[keep], length[keep]
    colors, widths = np.array(colors)[keep], np.array(widths)[keep]
    axis /= length[:, None]
    helper = np.where(np.abs(axis[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    u = np.cross(axis, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(axis, u)
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = (np.cos(ang)[None, :, None] * u[:, None] + np.sin(ang)[None, :, None] * w[:, None])
    ring *= widths[:, None, None]
    verts = np.concatenate([p0[:, None] + ring, p1[:, None] + ring], axis=1)  # (S, 2k, 3)
    k = segments
    i = np.arange(k)
    j = (i + 1) % k
    quad = np.concatenate([np.stack([i, j, k + j], 1), np.stack([i, k + j, k + i], 1)])
    faces = (quad[None] + (2 * k * np.arange(len(p0)))[:, None, None]).reshape(-1, 3)
    vcol = np.repeat(colors, 2 * k, axis=0)
    return verts.reshape(-1, 3), faces.astype(np.uint32), vcol


def external_view(scene, eyes=None, *, size=PICTURE["size"], spp: int = PICTURE["spp"],
                  origin=None, target=None, muscles: bool = True, seed: int = 0) -> np.ndarray:
    """Render the body scene from outside, muscles coloured by activation; linear RGB.

    Parameters
    ----------
    scene:
        A :class:`~biolab.bridge.BodyScene` (its model, data and geometry are used as posed now).
    eyes:
        The eyes (``body.eyes()``): by default the camera looks at the body from in front of
        them, ``PICTURE["azimuth"]`` degrees to the side and ``PICTURE["elevation"]`` above.
    size:
        (width, height) in pixels.
    spp:
        Samples per pixel.
    origin, target:
        Camera position and the point it looks at (world, metres); override the default view.
    muscles:
        Draw the tendon-driven actuators as tubes (bones then turn bone-white).
    seed:
        Sampler seed.

    Returns
    -------
    np.ndarray
        (height, width, 3) float32 linear radiance.
    """
    import mitsuba as mi

    from ..render.renderer import mi_render

    width, height = (check_range("picture", "size", s, 16, 4096, integer=True) for s in size)
    spp = check_range("picture", "spp", spp, 1, 65536, integer=True)
    model, data, gm = scene.model, scene.data, scene.meshes
    verts = gm.world_vertices(data.geom_xpos, data.geom_xmat)
    colors = scene.geom_colors[gm.slot]
    faces = gm.faces
    if muscles:
        parts = actuator_parts(model, scene.parts)
        mv, mf, mc = muscle_tubes(model, data, parts)
        if len(mf):
            is_body = ~np.isin(scene.parts[scene.geoms], PROPS)
            colors = np.where(is_body[gm.slot][:, None], np.asarray(PICTURE["bone"]), colors)
            faces = np.concatenate([faces, mf + len(verts)])
            verts, colors = np.concatenate([verts, mv]), np.concatenate([colors, mc])
    origin, target = camera_pose(scene, eyes, origin, target)
    props = mi.Properties()
    props["bsdf"] = mi.load_dict({"type": "diffuse",
                                  "reflectance": {"type": "mesh_attribute", "name": "vertex_color"}})
    mesh = mi.Mesh("picture", len(verts), len(faces), props)
    mesh.add_attribute("vertex_color", 3, colors.astype(np.float32).ravel())
    params = mi.traverse(mesh)
    params["vertex_positions"] = mi.Float(verts.astype(np.float32).ravel())
    params["faces"] = mi.UInt32(faces.ravel())
    params.update()
    camera = mi.load_dict({
        "type": "perspective", "fov": PICTURE["fov"], "fov_axis": "x",
        "to_world": mi.ScalarTransform4f().look_at(origin=origin.tolist(), target=target.tolist(), up=[0, 0, 1]),
        "film": {"type": "hdrfilm", "width": width, "height": height, "pixel_format": "rgb"},
        "sampler": {"type": "independent", "sample_count": spp}})
    view = mi.load_dict({"type": "scene", **scene.lights, "picture": mesh})
    return np.asarray(mi_render(view, sensor=camera, spp=spp, seed=seed), dtype=np.float32)[..., :3]


def display_image(image: np.ndarray, percentile: float = 99.0) -> np.ndarray:
    """sRGB of a linear image, white at the ``percentile`` of its pixels' brightest channel."""
    from ..viz import srgb_encode

    white = max(float(np.percentile(image.max(axis=2), percentile)), 1e-12)
    return srgb_encode(np.clip(image / white, 0, 1))


def camera_pose(scene, eyes=None, origin=None, target=None, azimuth: float = PICTURE["azimuth"],
                elevation: float = PICTURE["elevation"], distance: float = PICTURE["distance"]):
    """Where :func:`external_view`'s camera stands and what it looks at, world metres.

    Parameters
    ----------
    scene, eyes, origin, target:
        As :func:`external_view`: by default the camera looks at the centre of the body's geoms
        from in front of the eyes' mean gaze (or from the body's front, -y, without eyes).
    azimuth, elevation, distance:
        Degrees to the body's left (negative: its right) and above, and metres away.

    Returns
    -------
    (origin, target)
        Two (3,) arrays; pass them to :func:`external_view` to keep a camera fixed over frames.
    """
    data = scene.data
    body = ~np.isin(scene.parts[scene.geoms], PROPS)
    if target is None:
        pts = data.geom_xpos[scene.geoms[body]] if body.any() else data.geom_xpos[scene.geoms]
        target = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    target = _point(target, "target")
    if origin is None:
        if eyes:
            gaze = np.mean([e.gaze for e in eyes], axis=0)
            front = np.array([gaze[0], gaze[1], 0.0])
        else:
            front = np.array([0.0, -1.0, 0.0])
        if np.linalg.norm(front) < 1e-6:
            front = np.array([0.0, -1.0, 0.0])
        front /= np.linalg.norm(front)
        az, el = np.radians(azimuth), np.radians(elevation)
        side = np.cross([0.0, 0.0, 1.0], front)
        direction = np.cos(el) * (np.cos(az) * front + np.sin(az) * side) + np.sin(el) * np.array([0, 0, 1.0])
        origin = target + distance * direction
    origin = _point(origin, "camera origin")
    if np.linalg.norm(origin - target) < 1e-6:
        raise BiolabError("the camera origin and its target must differ")
    return origin, target


def _point(value, what: str) -> np.ndarray:
    p = np.asarray(value, float)
    if p.shape != (3,) or not np.isfinite(p).all():
        raise BiolabError(f"{what} {value!r} must be three finite numbers x,y,z (metres)")
    return p


def plot_body(scene, eyes, *, onv=None, retina_spp: int = 16, activation: bool = True, **view):
    """The external view beside both retinas' response maps of the same instant.

    Parameters
    ----------
    scene:
        A :class:`~biolab.bridge.BodyScene`.
    eyes:
        The two eyes (``body.eyes()``), left then right.
    onv:
        The ONVs of this instant (:meth:`BodyScene.render`); ``None`` renders them at ``retina_spp``.
    activation:
        Colour the bones the retinas see by the mean activation of each part's muscles first.
    **view:
        Passed to :func:`external_view` (size, spp, origin, target, muscles, seed).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from ..viz import plot_response, white_point

    eyes = list(eyes)
    if len(eyes) != 2:
        raise BiolabError(f"plot_body draws two eyes (left, right); got {len(eyes)}")
    if activation:
        colour_by_activation(scene)
    if onv is None:
        onv = scene.render(eyes, spp=retina_spp)
    image = external_view(scene, eyes, **view)
    fig = Figure(figsize=(17, 5.6), facecolor="black")
    FigureCanvasAgg(fig)
    grid = fig.add_gridspec(1, 3, width_ratios=[1.45, 1, 1])
    ax = fig.add_subplot(grid[0])
    ax.imshow(display_image(image))
    ax.set_axis_off()
    ax.set_title("external view: muscles by group, brightness = activation", color="0.85")
    tone_white = white_point([onv.onv[0], onv.onv[1]], [onv.retinas[0], onv.retinas[1]])
    for k in range(2):
        axk = fig.add_subplot(grid[k + 1])
        plot_response(onv.onv[k], onv.retinas[k], ax=axk, white=tone_white,
                      title=f"{onv.eyes[k]} eye, spp={onv.meta.get('spp')}")
        axk.set_facecolor("black")
        axk.tick_params(colors="0.85")
        axk.title.set_color("0.85")
        axk.xaxis.label.set_color("0.85")
        axk.yaxis.label.set_color("0.85")
    return fig
