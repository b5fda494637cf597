"""The built body: model, data, muscle groups, eyes, cannon, and ways to look at it."""

from __future__ import annotations

import mujoco
import numpy as np

from ..errors import BiolabError, check_range
from ..eye import Eye
from .cannon import Cannon
from .defaults import NECK_TONE_FLOOR, BodyConfig
from .eyes import SIDES
from .groups import MuscleGroup, body_parts, check_group, geom_parts, muscle_groups
from .posture import seated_qpos


class Body:
    """A seated musculoskeletal human in MuJoCo (build it with :func:`biolab.body.build_body`).

    Attributes
    ----------
    model, data:
        ``mujoco.MjModel`` and ``mujoco.MjData``; the world is z up, metres, and it is also the
        Mitsuba world frame of the body scene.
    config:
        The :class:`~biolab.body.defaults.BodyConfig` it was built with.
    geom_parts:
        Part of every geom (length ``model.ngeom``), from :data:`biolab.body.groups.PARTS`.
    cannon:
        The :class:`~biolab.body.cannon.Cannon`.
    seated_qpos:
        The pose :meth:`reset` restores.
    """

    def __init__(self, model: mujoco.MjModel, config: BodyConfig, info: dict, neck_actuators: np.ndarray):
        self.model, self.config = model, config
        self.data = mujoco.MjData(model)
        self.vertebrae = info["vertebrae"]
        self.neck_muscles = info["neck_muscles"]
        self.immobilised_joints = tuple(info["removed_joints"])
        self.geom_parts = geom_parts(model)
        self._groups = muscle_groups(model, neck_actuators)
        self.eye_bodies = {s: model.body(f"eye_{s}").id for s in SIDES}
        self.eye_joints = {(s, a): model.joint(f"eye_{s}_{a}").id for s in SIDES for a in ("theta", "phi")}
        self.eye_actuators = {(s, a): model.actuator(f"eye_{s}_{a}").id for s in SIDES for a in ("theta", "phi")}
        self.head_eyes_site = model.site("head_eyes").id
        self.head_body = model.body("head").id
        self.seated_qpos = seated_qpos(model, config.hip_flexion, config.knee_flexion)
        self.cannon = Cannon(model, self.data)
        self.reset()

    # -- simulation ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Back to the seated pose at rest: zero activations, eyes straight ahead, balls parked."""
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.seated_qpos
        self.cannon.park()
        mujoco.mj_forward(self.model, self.data)

    def step(self, n: int = 1) -> None:
        """Advance the simulation by ``n`` steps of ``model.opt.timestep``."""
        n = check_range("body", "steps", n, 0, None, integer=True)
        for _ in range(n):
            mujoco.mj_step(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulated time since :meth:`reset`, seconds."""
        return float(self.data.time)

    # -- muscles ------------------------------------------------------------------------------
    def group(self, name: str) -> MuscleGroup:
        """The muscle group ``name`` (neck, left_arm, right_arm, left_leg, right_leg, torso)."""
        return self._groups[check_group(name)]

    @property
    def groups(self) -> dict[str, MuscleGroup]:
        """Every muscle group by name."""
        return dict(self._groups)

    @property
    def muscles(self) -> np.ndarray:
        """Actuator ids of every muscle (the eyes' servos excluded)."""
        return np.concatenate([g.actuators for g in self._groups.values()])

    def neck_tone(self, floor: float = NECK_TONE_FLOOR) -> np.ndarray:
        """Constant neck activations that hold the head upright in the seated pose.

        Static optimisation (:func:`biolab.control.solve_activations`) at the upright pose (zero
        velocity): activations ``a`` in [0, 1] minimising ``|Mᵀ(g ⊙ a + b) − τ|² + 10⁻⁴ |a − floor|²``
        (torques in N·m) over the 21
        neck DOFs, where M are the neck muscles' moment arms, g and b MuJoCo's muscle gain and
        bias (``mju_muscleGain``, ``mju_muscleBias``) at their current lengths and τ the gravity
        torque less the passive joint torque. The result balances gravity while keeping every
        muscle as close to ``floor`` as it can: that co-contraction is what makes the balance
        stable (with ``floor`` near zero the upright equilibrium buckles, see docs/body.md).

        Returns
        -------
        numpy.ndarray
            One activation per neck muscle, in ``group("neck").actuators`` order.
        """
        from ..control import force_affine, moment_matrix, solve_activations

        floor = check_range("neck_tone", "floor", floor, 0, 0.5)
        m = self.model
        d = mujoco.MjData(m)
        d.qpos[:] = self.seated_qpos
        mujoco.mj_forward(m, d)
        neck = self.group("neck")
        dofs = m.jnt_dofadr[neck.joints]
        moment = moment_matrix(m, d)[np.ix_(neck.actuators, dofs)]
        gain, bias = force_affine(m, d, neck.actuators)
        need = d.qfrc_bias[dofs] - d.qfrc_passive[dofs] - moment.T @ bias
        n = len(neck.actuators)
        return solve_activations(moment * gain[:, None], need, np.zeros(n), np.ones(n),
                                 effort_weight=1e-4, rest_activation=floor).activation

    def moment_matrix(self, data: mujoco.MjData | None = None) -> np.ndarray:
        """Dense actuator moment arms (nu, nv) from MuJoCo's sparse ``actuator_moment``."""
        from ..control import moment_matrix

        return moment_matrix(self.model, self.data if data is None else data)

    # -- head and eyes ------------------------------------------------------------------------
    def head_pitch(self) -> float:
        """Elevation of the head's forward axis above the horizontal, degrees (negative: down)."""
        forward = self.data.xmat[self.head_body].reshape(3, 3)[:, 0]
        return float(np.degrees(np.arcsin(np.clip(forward[2], -1, 1))))

    def head_pose(self) -> np.ndarray:
        """4×4 world pose of the eyes' head frame (site ``head_eyes``: +z forward, +y up, +x left)."""
        pose = np.eye(4)
        pose[:3, :3] = self.data.site_xmat[self.head_eyes_site].reshape(3, 3)
        pose[:3, 3] = self.data.site_xpos[self.head_eyes_site]
        return pose

    def set_gaze(self, theta: float, phi: float, side: str | None = None) -> None:
        """Turn one eye (``side`` 'left'/'right') or both to (θ, φ) degrees, kinematically: the
        joints jump there at rest and the servos hold the new angles."""
        sides = SIDES if side is None else (side,)
        for s in sides:
            if s not in SIDES:
                raise BiolabError(f"body: unknown eye {s!r}; known: left, right")
            for angle, value in (("theta", theta), ("phi", phi)):
                j = self.eye_joints[(s, angle)]
                lo, hi = np.degrees(self.model.jnt_range[j])
                value = check_range(f"eye {s}", angle, value, round(lo, 6), round(hi, 6))
                self.data.qpos[self.model.jnt_qposadr[j]] = np.radians(value)
                self.data.qvel[self.model.jnt_dofadr[j]] = 0.0
                self.data.ctrl[self.eye_actuators[(s, angle)]] = np.radians(value)
        mujoco.mj_forward(self.model, self.data)

    def eyes(self, **eye_params) -> tuple[Eye, Eye]:
        """The (left, right) :class:`biolab.eye.Eye` at the MuJoCo eye bodies' current poses.

        ``Eye.head`` is the world pose of the ``head_eyes`` site, ``Eye.position`` the eye
        centre in that frame (±IPD/2 on x), θ and φ the eye joints' angles; so
        ``Eye.to_world()`` equals the eye body's world pose. ``eye_params`` go to every Eye
        (layout, seed, optics…).
        """
        head = self.head_pose()
        out = []
        for s in SIDES:
            b = self.eye_bodies[s]
            position = np.linalg.solve(head, np.append(self.data.xpos[b], 1.0))[:3]
            theta = np.degrees(self.data.qpos[self.model.jnt_qposadr[self.eye_joints[(s, "theta")]]])
            phi = np.degrees(self.data.qpos[self.model.jnt_qposadr[self.eye_joints[(s, "phi")]]])
            out.append(Eye(side=s, position=tuple(position), theta=float(theta), phi=float(phi), head=head,
                           **eye_params))
        return tuple(out)

    def eye_pose(self, side: str) -> np.ndarray:
        """4×4 world pose of a MuJoCo eye body."""
        pose = np.eye(4)
        b = self.eye_bodies[side]
        pose[:3, :3] = self.data.xmat[b].reshape(3, 3)
        pose[:3, 3] = self.data.xpos[b]
        return pose

    # -- display ------------------------------------------------------------------------------
    def summary(self) -> dict[str, dict[str, int]]:
        """Counts per muscle group: muscles, joints, tendons."""
        return {n: {"muscles": len(g.actuators), "joints": len(g.joints), "tendons": len(g.tendons)}
                for n, g in self._groups.items()}

    def __repr__(self) -> str:
        m = self.model
        rows = ", ".join(f"{n} {c['muscles']}" for n, c in self.summary().items())
        return (f"Body(myofullbody seated, {len(self.muscles)} muscles: {rows}; "
                f"{m.njnt} joints, nq {m.nq}, {m.nbody} bodies, {m.ngeom} geoms, "
                f"mass {self.mass():.1f} kg, t = {self.time:.3f} s)")

    def mass(self) -> float:
        """Mass of the human (stool, cannon and balls excluded), kg."""
        parts = body_parts(self.model)
        return float(sum(self.model.body_mass[b] for b in range(self.model.nbody)
                         if parts[b] not in ("floor", "stool", "cannon", "ball")))

    def render(self, width: int = 480, height: int = 480, camera: str | int = -1) -> np.ndarray:
        """An RGB picture from MuJoCo's offscreen renderer (needs OpenGL: EGL or OSMesa)."""
        try:
            renderer = mujoco.Renderer(self.model, height=height, width=width)
        except Exception as exc:  # no GL context from the platform MuJoCo picked at import
            raise BiolabError(f"body: MuJoCo cannot render here ({exc}); install EGL or OSMesa and set "
                              "MUJOCO_GL=egl (or osmesa) before mujoco is first imported") from None
        try:
            cam = mujoco.MjvCamera()
            cam.lookat[:] = self.data.xpos[self.head_body] - [0, 0, 0.45]
            cam.distance, cam.azimuth, cam.elevation = 2.6, 120.0, -15.0  # from the front left
            renderer.update_scene(self.data, camera=cam if camera == -1 else camera)
            return renderer.render()
        finally:
            renderer.close()

    def _repr_png_(self):
        try:
            image = self.render()
        except BiolabError:
            return None  # the notebook shows the text repr instead
        import matplotlib.pyplot as plt

        from ..viz import figure_png

        fig, ax = plt.subplots(figsize=(4.8, 4.8))
        ax.imshow(image)
        ax.set_axis_off()
        ax.set_title(repr(self).split(";")[0] + ")", fontsize=7)
        return figure_png(fig)

