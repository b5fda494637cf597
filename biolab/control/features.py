"""What the motor DNNs of one neuromuscular complex sense: their input vectors, defined once.

Voluntary DNN input (``MotorFeatures.voluntary``) in MuJoCo's world frame, z up (the seated
body's pelvis and thorax are welded to the world, so it is also the trunk's frame), SI units:

====================  =====  ==========================================================
``e``                 3      planned point minus effector, ``x_ref(t) − x`` (m)
``ė``                 3      planned velocity minus effector velocity, ``v_ref − J q̇`` (m/s)
``a_ref``             3      planned acceleration (m/s²), the plan's feedforward
``q``                 n_j    the complex's joint angles (rad; slide joints m)
``q̇``                 n_j    their velocities
``act``               n_m    the complex's current muscle activations
====================  =====  ==========================================================

The plan is the teacher's: a minimum-jerk path (:class:`~biolab.control.MinimumJerk`) from the
effector's position when the reach starts to the target. It is the only non-learned part of the
controller; the DNNs replace the teacher's inverse dynamics and static optimisation.

Reflex DNN input (``MotorFeatures.reflex``): per muscle, strain ``(L − L_ref) / L0`` then strain
rate ``(V − V_ref) / L0`` (1/s), where ``L``, ``V`` are the muscle's actuator length and velocity,
``L0`` its optimal fibre length (MuJoCo's ``(lengthrange₁ − lengthrange₀) / (range₁ − range₀)``),
and the reference is the held posture: ``L_ref`` the lengths when the plan ends and the complex
starts holding the target, ``V_ref = 0``. Before the hold both are zero.

Outputs: the voluntary DNN gives the activations for the next control step, ``a(t + dt)``; the
reflex DNN an adjustment added to them. (The teacher's own output is stored as the change
``Δa = a(t + dt) − a(t)``; learning the change itself was tried and drifts in closed loop: each
step's error is integrated into the activation, while an absolute activation is corrected every
step. On a 2-trial imitation test the end-point error was 6.3 cm learning ``Δa`` and 2.1 cm
learning ``a(t + dt)``, against 15 cm for zero activations.)
"""

from __future__ import annotations

import mujoco
import numpy as np


class MotorFeatures:
    """The input vectors of one complex's voluntary and reflex DNNs (module docstring).

    Parameters
    ----------
    model
        The MuJoCo model.
    actuators, joints
        The complex's muscle actuator ids and its (hinge or slide) joint ids.
    site
        Its end-effector site id.
    """

    def __init__(self, model: mujoco.MjModel, actuators, joints, site: int):
        self.model = model
        self.actuators = np.asarray(actuators, dtype=int)
        self.joints = np.asarray(joints, dtype=int)
        self.site = int(site)
        self.qadr = model.jnt_qposadr[self.joints]
        self.dofs = model.jnt_dofadr[self.joints]
        self.actadr = model.actuator_actadr[self.actuators]
        prm = model.actuator_gainprm[self.actuators]
        lr = model.actuator_lengthrange[self.actuators]
        self.optimal_length = (lr[:, 1] - lr[:, 0]) / (prm[:, 1] - prm[:, 0])
        self._jac = np.zeros((3, model.nv))

    @classmethod
    def of(cls, body, group: str) -> "MotorFeatures":
        """The features of a :class:`~biolab.body.Body`'s group (``left_arm``, …)."""
        g = body.group(group)
        return cls(body.model, g.actuators, g.joints, g.end_effector_site)

    @property
    def muscles(self) -> int:
        return len(self.actuators)

    @property
    def voluntary_size(self) -> int:
        return 9 + 2 * len(self.joints) + self.muscles

    @property
    def reflex_size(self) -> int:
        return 2 * self.muscles

    def activation(self, data: mujoco.MjData) -> np.ndarray:
        return data.act[self.actadr].copy()

    def effector(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Effector position (m) and velocity (m/s), after ``mj_step1`` or ``mj_forward``."""
        mujoco.mj_jacSite(self.model, data, self._jac, None, self.site)
        return data.site_xpos[self.site].copy(), self._jac @ data.qvel

    def voluntary(self, data: mujoco.MjData, reference) -> np.ndarray:
        """The voluntary DNN's input for the plan's ``(x_ref, v_ref, a_ref)`` now."""
        x_ref, v_ref, a_ref = reference
        x, v = self.effector(data)
        return np.concatenate([x_ref - x, v_ref - v, a_ref, data.qpos[self.qadr], data.qvel[self.dofs],
                               data.act[self.actadr]])

    def lengths(self, data: mujoco.MjData) -> np.ndarray:
        """The muscles' actuator lengths (the reference a hold latches)."""
        return data.actuator_length[self.actuators].copy()

    def reflex(self, data: mujoco.MjData, reference_length: np.ndarray | None) -> np.ndarray:
        """The reflex DNN's input: strain and strain-rate deviations from the held posture.

        ``reference_length`` None (not holding yet) gives zeros.
        """
        if reference_length is None:
            return np.zeros(self.reflex_size)
        strain = (data.actuator_length[self.actuators] - reference_length) / self.optimal_length
        rate = data.actuator_velocity[self.actuators] / self.optimal_length
        return np.concatenate([strain, rate])
