"""What the motor DNNs of one neuromuscular complex sense: their input vectors, defined once.

Voluntary state (``MotorFeatures.voluntary``) in MuJoCo's world frame, z up (the seated body's
pelvis and thorax are welded to the world, so it is also the trunk's frame), SI units:

====================  =====  ==========================================================
``e``                 3      planned point minus effector, ``x_ref(t) − x`` (m)
``ė``                 3      planned velocity minus effector velocity, ``v_ref − J q̇`` (m/s)
``a_ref``             3      planned acceleration (m/s²), the plan's feedforward
``q``                 n_j    the complex's joint angles (rad; slide joints m)
``q̇``                 n_j    their velocities
``act``               n_m    the complex's current muscle activations
====================  =====  ==========================================================

The voluntary DNN's input is this state without ``act`` (``MotorFeatures.voluntary_inputs``
values); the training data keeps ``act`` because the label needs it.

The neck's effector is the head's frame (``head_eyes``), its target an orientation
(:class:`~biolab.control.HeadController`): there ``e`` is the rotation vector from the head's
frame to the planned one (rad, world frame), ``ė`` the planned angular velocity minus the head's
(rad/s) and ``a_ref`` the planned angular acceleration (rad/s²), the same 9 values in the same
places, so every network, dataset and trainer treats the five complexes alike.

The plan is the teacher's: a minimum-jerk path (:class:`~biolab.control.MinimumJerk`) from the
effector's position when the reach starts to the target. It is the only non-learned part of the
controller; the DNNs replace the teacher's inverse dynamics and static optimisation.

Reflex DNN input (``MotorFeatures.reflex``): per muscle, strain ``(L − L_ref) / L0`` then strain
rate ``(V − V_ref) / L0`` (1/s), where ``L``, ``V`` are the muscle's actuator length and velocity,
``L0`` its optimal fibre length (MuJoCo's ``(lengthrange₁ − lengthrange₀) / (range₁ − range₀)``),
and the reference is the held posture: ``L_ref`` the lengths when the plan ends and the complex
starts holding the target, ``V_ref = 0``. Before the hold both are zero.

Output: the voluntary DNN gives desired activations, the teacher's static optimisation without
the one-step bounds of activation dynamics (``Command.desired``); the reflex DNN an adjustment
added to them; the controller moves the activations towards their sum as fast as activation
dynamics allow. The voluntary DNN is thus a learnt inverse dynamics and static optimisation: a
map from the state and the plan to activations. Three alternatives were tried on a 96-trial
left-arm set and stopped after 3-4 epochs, when they had shown they fail (validation MSE, in
activation², against a trivial predictor): the change ``Δa`` with the current activations as
inputs, 3.58e-4, no better than predicting no change (3.58e-4); the teacher's next (bounded)
activation with those inputs, 0.018, fifty times copying the current activation (3.6e-4);
without them, 0.042 of a variance of 0.064. A rate limit often pins the teacher's next
activation to the current one, a record of the past that the state does not show; the desired
activation depends on the state and the plan alone.

The teacher of the labels co-contracts (:data:`~biolab.control.policy.MOTOR_TONE`): with least
effort its desired activations, approached at the rate of activation dynamics, end a reach 5 cm
off where the teacher ends 0.4 cm off; with the floor, 0.9 cm (``biolab eval motor`` runs the
labels as a policy beside the DNNs).

Coordination DNN input (``MotorFeatures.coordination``): ``q``, ``q̇`` as above, then ``τ``, the
generalized forces (N·m) the muscles must add at this state, per joint: the teacher's stages 1-3
(task law, projection, inverse dynamics; ``Demand.torque``), computed, not learnt. It replaces
only the static optimisation, a muscle coordination network in the manner of Lee, Park, Lee &
Lee 2019 ("Scalable muscle-actuated human simulation and control", SIGGRAPH), and is trained on
the optimisation's own objective (:mod:`biolab.train.motor`), not on its activations. A *paced*
coordination DNN also sees the current activations ``act``, last, and gives the next step's
activations within the reach of activation dynamics, as the teacher's bounded optimisation does
(:class:`~biolab.nets.ScaledNet`'s ``pace``).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..errors import BiolabError
from .teacher import rotation_error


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
    task
        ``"position"`` (a hand or foot) or ``"orientation"`` (the head's frame; module docstring).
    """

    def __init__(self, model: mujoco.MjModel, actuators, joints, site: int, task: str = "position"):
        if task not in ("position", "orientation"):
            raise BiolabError(f"task {task!r} must be 'position' or 'orientation'")
        self.model, self.task = model, task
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
        """The features of a :class:`~biolab.body.Body`'s group (``left_arm``, …, ``neck``: orientation)."""
        g = body.group(group)
        return cls(body.model, g.actuators, g.joints, g.end_effector_site,
                   "orientation" if group == "neck" else "position")

    @property
    def muscles(self) -> int:
        return len(self.actuators)

    @property
    def voluntary_size(self) -> int:
        """Values of :meth:`voluntary` (the DNN's inputs, then the current activations)."""
        return 9 + 2 * len(self.joints) + self.muscles

    @property
    def voluntary_inputs(self) -> int:
        """Inputs of the voluntary DNN: :meth:`voluntary` without the activations."""
        return 9 + 2 * len(self.joints)

    def coordination_inputs(self, paced: bool = False) -> int:
        """Inputs of the coordination DNN (:meth:`coordination`)."""
        return 3 * len(self.joints) + (self.muscles if paced else 0)

    @property
    def reflex_size(self) -> int:
        return 2 * self.muscles

    def activation(self, data: mujoco.MjData) -> np.ndarray:
        return data.act[self.actadr].copy()

    def effector(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Effector position (m) and velocity (m/s), after ``mj_step1`` or ``mj_forward``; for an
        orientation task its frame (3×3, world) and angular velocity (rad/s)."""
        if self.task == "orientation":
            mujoco.mj_jacSite(self.model, data, None, self._jac, self.site)
            return data.site_xmat[self.site].reshape(3, 3).copy(), self._jac @ data.qvel
        mujoco.mj_jacSite(self.model, data, self._jac, None, self.site)
        return data.site_xpos[self.site].copy(), self._jac @ data.qvel

    def voluntary(self, data: mujoco.MjData, reference) -> np.ndarray:
        """The voluntary state for the plan's ``(x_ref, v_ref, a_ref)`` now (module docstring;
        for an orientation task ``x_ref`` is a 3×3 world rotation)."""
        x_ref, v_ref, a_ref = reference
        x, v = self.effector(data)
        e = rotation_error(x, np.asarray(x_ref)) if self.task == "orientation" else x_ref - x
        return np.concatenate([e, v_ref - v, a_ref, data.qpos[self.qadr], data.qvel[self.dofs],
                               data.act[self.actadr]])

    def coordination(self, data: mujoco.MjData, torque: np.ndarray, paced: bool = False) -> np.ndarray:
        """The coordination DNN's input: joint angles, velocities and the generalized forces the
        muscles must add (``Demand.torque``, one per joint; module docstring); ``paced``, then
        the current activations too."""
        parts = [data.qpos[self.qadr], data.qvel[self.dofs], torque]
        return np.concatenate(parts + [data.act[self.actadr]] if paced else parts)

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
