"""The body scene: every visible MuJoCo geom in one Mitsuba mesh that follows the simulation.

Design (measured in ``benchmarks/bench_bridge.py``)
--------------------------------------------------
All visible geoms are triangulated in their own geom frames once (:mod:`.geometry`; bone meshes
decimated to a triangle budget), concatenated into **one** Mitsuba mesh whose vertices carry
their geom's slot and whose ``vertex_color`` attribute carries their part's colour. A vision
frame then costs:

1. *pose sync*: MuJoCo's ``geom_xmat``/``geom_xpos`` of the G geoms (G × 12 floats) go to Dr.Jit
   as one array; one kernel gathers each vertex's geom frame and writes all world positions
   into the mesh's ``vertex_positions``; Mitsuba then rebuilds the Embree BVH of the one mesh,
   which sits in a shape group (a nested BVH, built at Embree's default quality: up to 2.6x
   faster than the "high" quality of Mitsuba's top-level BVH);
2. the render of both retinas (``biolab.render.RetinaRenderer``, one kernel for both views).

The pose array is data, not code: new poses re-run the same kernels (no recompilation), and an
unchanged pose skips the update and the BVH rebuild altogether.

Conventions: the MuJoCo world frame (z up, metres) is the Mitsuba world frame of the scene; the
eyes come as :class:`biolab.eye.Eye` objects whose ``to_world`` is in that frame (the ``Body``
contract, ``body.eyes()``). The eyes' own globes are left out of the scene, so they cannot
occlude their rays, and so is whatever of the head's decimated meshes reaches into them.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..backend import use_variant
from ..errors import BiolabError, check_range
from .colors import brightness, part_color
from .geometry import faces_near, geom_meshes

#: Defaults of the bridge, in one place.
DEFAULTS = dict(
    mesh_triangles=6000,                 # triangle budget of all mesh geoms (None: full meshes)
    chord_error=5e-4,                    # tessellation of spheres, capsules, cylinders (metres)
    visible_groups=(0, 1, 2),            # MuJoCo's default visible geom groups (mjvOption)
    hidden_parts=("eye_left", "eye_right"),
    color_mode="parts",                  # or "skin"
    nested_bvh=True,                     # the mesh in a shape group (see _build); False: top level
    sky=0.3,                             # radiance of the constant sky (W m^-2 sr^-1, grey)
    sun=3.0,                             # irradiance of the directional sun (W m^-2, white)
    sun_direction=(0.3, 0.2, -1.0),      # where the sunlight travels (world, z up)
    bsdf_samples=0,                      # direct integrator: light by emitter samples only
)
#: Clearance kept around a hidden geom (an eye's globe) in its parent body's meshes, metres.
CARVE_MARGIN = 5e-4


def visible_geoms(model, geom_parts: Sequence[str], visible_groups=DEFAULTS["visible_groups"],
                  hidden_parts=DEFAULTS["hidden_parts"]) -> np.ndarray:
    """Ids of the geoms the bridge renders: in a visible group, not transparent, part not hidden.

    Parameters
    ----------
    model:
        ``mujoco.MjModel``.
    geom_parts:
        (ngeom,) part name of each geom.
    visible_groups:
        Geom groups to render (MuJoCo's viewer shows 0, 1 and 2 by default).
    hidden_parts:
        Parts left out of the scene (the eyes' globes, so they never occlude their own rays).
    """
    parts = _check_parts(model, geom_parts)
    groups = np.isin(model.geom_group, np.asarray(visible_groups, int))
    opaque = model.geom_rgba[:, 3] > 0
    shown = ~np.isin(parts, np.asarray(list(hidden_parts), dtype=object))
    return np.flatnonzero(groups & opaque & shown)


def _check_parts(model, geom_parts) -> np.ndarray:
    parts = np.asarray(list(geom_parts), dtype=object)
    if parts.shape != (model.ngeom,):
        raise BiolabError(f"geom_parts must name the part of each of the model's {model.ngeom} geoms; "
                          f"got {parts.shape[0]} names")
    return parts


class BodyScene:
    """A MuJoCo model's visible geoms as a Mitsuba scene, posed from an ``MjData`` every frame.

    Parameters
    ----------
    model, data:
        ``mujoco.MjModel`` and its ``mujoco.MjData`` (poses are read from ``data.geom_xpos`` and
        ``data.geom_xmat``: run ``mj_forward`` or ``mj_step`` before :meth:`sync`).
    geom_parts:
        (ngeom,) the part of each geom (``Body.geom_parts``): colours and activation groups.
    mesh_triangles, chord_error, visible_groups, hidden_parts, color_mode, nested_bvh, sky, sun,
    sun_direction, bsdf_samples:
        See :data:`DEFAULTS`.
    variant:
        Mitsuba variant or mode; default the active one.

    Examples
    --------
    >>> scene = BodyScene(body.model, body.data, body.geom_parts)
    >>> onv = scene.render(body.eyes())          # sync the poses, render both retinas
    """

    def __init__(self, model, data, geom_parts: Sequence[str], *, variant: str | None = None, **config):
        unknown = set(config) - set(DEFAULTS)
        if unknown:
            raise BiolabError(f"BodyScene: unknown setting(s) {sorted(unknown)}; known: {sorted(DEFAULTS)}")
        self.config = {**DEFAULTS, **config}
        self.variant = use_variant(variant)
        self.model, self.data = model, data
        self.parts = _check_parts(model, geom_parts)
        c = self.config
        self.geoms = visible_geoms(model, self.parts, c["visible_groups"], c["hidden_parts"])
        self.meshes = self._carved(geom_meshes(model, self.geoms, mesh_triangles=c["mesh_triangles"],
                                               chord_error=c["chord_error"]))
        self.scene = self._build()
        self._last_pose = None
        self._renderer = None
        self.set_activation(None)
        self.sync()

    # -- construction -----------------------------------------------------------------------
    def _carved(self, meshes):
        """Drop the triangles of a hidden geom's parent body that reach into its bounding sphere.

        An eye sits in its orbit; decimating the skull can pull the orbit's walls into the
        globe, where they would occlude the eye's rays (which start on its retina). MuJoCo's
        full meshes leave the globe free, so nothing of the parent body belongs inside it.
        """
        import mujoco

        model = self.model
        data = mujoco.MjData(model)  # the rest pose's kinematics, leaving the caller's data alone
        data.qpos[:] = self.data.qpos
        mujoco.mj_kinematics(model, data)
        hidden = np.flatnonzero(np.isin(self.parts, np.asarray(list(self.config["hidden_parts"]), dtype=object)))
        if not hidden.size:
            return meshes
        world = meshes.world_vertices(data.geom_xpos, data.geom_xmat)
        owner = model.geom_bodyid[meshes.geoms][meshes.face_slot()]
        drop = np.zeros(meshes.n_faces, bool)
        for g in hidden:
            parent = model.body_parentid[model.geom_bodyid[g]]
            mine = np.flatnonzero(owner == parent)
            if mine.size:
                near = faces_near(world, meshes.faces[mine], data.geom_xpos[g], model.geom_rbound[g] + CARVE_MARGIN)
                drop[mine[near]] = True
        return meshes.without_faces(drop)

    def _build(self):
        import drjit as dr
        import mitsuba as mi

        c, gm = self.config, self.meshes
        sky = check_range("bridge", "sky", c["sky"], 0, None)
        sun = check_range("bridge", "sun", c["sun"], 0, None)
        props = mi.Properties()
        props["bsdf"] = mi.load_dict({"type": "diffuse",
                                      "reflectance": {"type": "mesh_attribute", "name": "vertex_color"}})
        mesh = mi.Mesh("body", len(gm.vertices), gm.n_faces, props)
        mesh.add_attribute("vertex_color", 3, np.zeros(3 * len(gm.vertices), np.float32))
        # Per-vertex constants of the pose kernel, opaque so no value is baked into its code.
        self._local = mi.Vector3f(*(gm.vertices[:, k] for k in range(3)))
        self._slot = mi.UInt32(gm.slot)
        dr.make_opaque(self._local, self._slot)
        #: The integrator and emitters (dicts for ``mi.load_dict``), shared by every view.
        bsdf_samples = check_range("bridge", "bsdf_samples", c["bsdf_samples"], 0, 64, integer=True)
        self.lights = {"integrator": {"type": "direct", "bsdf_samples": bsdf_samples}}
        if sky > 0:
            self.lights["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": [sky] * 3}}
        if sun > 0:
            direction = np.asarray(c["sun_direction"], float)
            if direction.shape != (3,) or not np.isfinite(direction).all() or not np.any(direction):
                raise BiolabError(f"sun_direction {c['sun_direction']!r} must be three finite numbers, not all 0")
            self.lights["sun"] = {"type": "directional", "direction": direction.tolist(),
                                  "irradiance": {"type": "rgb", "value": [sun] * 3}}
        if len(self.lights) == 1:
            raise BiolabError("the body scene needs light: give sky > 0 or sun > 0")
        scene = {"type": "scene", **self.lights}
        # The one mesh sits in a shape group seen through one identity instance: Mitsuba builds
        # a top-level Embree BVH at "high" quality (spatial splits) but a nested one at Embree's
        # default quality, up to 2.6x faster to rebuild every frame for the same triangles
        # (docs/bridge.md, benchmarks/bench_bridge.py), at a negligible cost per ray.
        if c["nested_bvh"]:
            scene["bodygroup"] = {"type": "shapegroup", "body": mesh}
            scene["bodyview"] = {"type": "instance", "shapegroup": {"type": "ref", "id": "bodygroup"}}
        else:
            scene["body"] = mesh
        scene = mi.load_dict(scene)
        self.params = mi.traverse(scene)
        prefix = "bodygroup.body." if c["nested_bvh"] else "body."
        self._keys = {k: prefix + k for k in ("faces", "vertex_positions", "vertex_color")}
        self.params[self._keys["faces"]] = mi.UInt32(gm.faces.ravel())
        self.params.update()
        return scene

    # -- per frame --------------------------------------------------------------------------
    def sync(self) -> bool:
        """Pose the mesh from ``data``'s current geom poses; returns whether anything moved."""
        import drjit as dr
        import mitsuba as mi

        g = self.geoms
        # (G, 4, 3): the columns of each geom's rotation, then its position (MuJoCo's xmat is
        # row-major, world = xmat @ local + xpos).
        pose = np.concatenate([self.data.geom_xmat[g].reshape(-1, 3, 3).transpose(0, 2, 1),
                               self.data.geom_xpos[g][:, None, :]], axis=1).astype(np.float32)
        if self._last_pose is not None and np.array_equal(pose, self._last_pose):
            return False
        if not np.isfinite(pose).all():
            raise BiolabError("the simulation's geom poses are not finite (the MuJoCo state diverged); "
                              "reset the data before rendering")
        self._last_pose = pose
        flat = mi.Float(pose.ravel())
        base = self._slot * 4
        axes = [dr.gather(mi.Vector3f, flat, base + k) for k in range(4)]
        loc = self._local
        world = mi.Point3f(axes[0] * loc.x + axes[1] * loc.y + axes[2] * loc.z + axes[3])
        self.params[self._keys["vertex_positions"]] = dr.ravel(world)
        self.params.update()
        return True

    def set_activation(self, activation=None) -> None:
        """Colour each part by :func:`~biolab.bridge.colors.brightness` of its activation.

        Parameters
        ----------
        activation:
            ``None`` (every part at its full colour) or a dict part → activation in [0, 1]
            (e.g. the mean activation of a muscle group); parts not named keep full colour.
        """
        import mitsuba as mi

        mode = self.config["color_mode"]
        colors = np.array([part_color(p, mode) for p in self.parts[self.geoms]], float)
        if activation is not None:
            unknown = set(activation) - set(self.parts)
            if unknown:
                raise BiolabError(f"activation names parts the model does not have: {sorted(unknown)}; "
                                  f"its parts: {sorted(set(self.parts))}")
            scale = np.array([brightness(activation[p]) if p in activation else 1.0
                              for p in self.parts[self.geoms]])
            colors *= scale[:, None]
        self.geom_colors = colors
        self.params[self._keys["vertex_color"]] = mi.Float(colors[self.meshes.slot].astype(np.float32).ravel())
        self.params.update()
        if self._renderer is not None:
            self._renderer.record_again()     # a frozen replay does not follow mesh attributes

    def renderer(self, eyes, spp: int = 1):
        """The :class:`~biolab.render.RetinaRenderer` of this scene for ``eyes`` (made once per count
        and spp), frozen (``RetinaRenderer.frozen``: the scene changes only through :meth:`sync`,
        which the replay follows, and :meth:`set_activation`, which records again)."""
        from ..render import RetinaRenderer

        eyes = list(eyes)
        r = self._renderer
        if r is None or len(r.eyes) != len(eyes) or r.spp != spp:
            r = self._renderer = RetinaRenderer(self.scene, eyes, spp=spp, variant=self.variant, frozen=True)
        else:
            r.set_eyes(eyes)
        return r

    def render(self, eyes, spp: int = 1, seed: int = 0):
        """Sync the poses from the simulation and render the ONVs of ``eyes`` (e.g. ``body.eyes()``).

        Parameters
        ----------
        eyes:
            :class:`~biolab.eye.Eye` objects posed in the MuJoCo world frame.
        spp:
            Samples per photoreceptor: the pinhole traces one ray per photoreceptor whatever
            the spp; more samples average the lighting (the sky's emitter samples).
        seed:
            Sampler seed.

        Returns
        -------
        biolab.render.OpticNerve
        """
        self.sync()
        return self.renderer(eyes, spp).render(seed=seed)

    def figure(self, eyes=None, **view):
        """A matplotlib figure of the external view (:func:`~biolab.bridge.picture.external_view`)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        from .picture import display_image, external_view

        view = {"size": (480, 360), "spp": 16, **view}
        fig = Figure(figsize=(6.4, 4.8), facecolor="black")
        FigureCanvasAgg(fig)
        ax = fig.add_subplot()
        ax.imshow(display_image(external_view(self, eyes, **view)))
        ax.set_axis_off()
        ax.set_title(repr(self).split(", parts")[0] + ")", color="0.85", fontsize=8)
        return fig

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        return (f"BodyScene({len(self.geoms)} geoms, {self.meshes.n_faces:,} triangles "
                f"(from {self.meshes.source_faces.sum():,}), parts {sorted(set(self.parts[self.geoms]))})")
