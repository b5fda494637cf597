"""Two eyes in the head: 12 mm, 7.5 g globes with θ and φ joints under position servos.

Where they sit: 31.5 mm either side of the midline (half the 63 mm interpupillary distance), at
the height of the orbit's deepest point in myo_sim's skull mesh, and 12 mm (one globe radius)
behind the corneal apex, which is put level with the front of the supra- and infraorbital rims
(:func:`eye_centre`). The eyes do not collide with anything.

Frames: each eye body's frame is biolab's eye frame (+z gaze, +y up, +x the eye's left); at
θ = φ = 0 it equals the head-fixed site ``head_eyes`` at the midpoint between the eyes (the
:class:`~biolab.eye.Eye` ``head`` frame). The θ hinge turns about the eye's +y, then the φ hinge
about its -x, so the eye body's rotation is ``R_y(θ) R_x(-φ)``, exactly biolab's ``rotation``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from .defaults import EYE_MASS_KG, EYE_PHI_RANGE, EYE_RADIUS_M, EYE_THETA_RANGE, BodyConfig
from .frames import Reference

SIDES = ("left", "right")
#: Eye frame axes (x = left, y = up, z = gaze) as columns in H (x forward, y up, z right).
EYE_IN_H = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])


def eye_centre(ref: Reference, ipd: float) -> np.ndarray:
    """Right eye's centre in H from the skull mesh's orbit (see module docstring)."""
    v, _ = ref.mesh_h("hat_skull")
    strip = v[np.abs(v[:, 2] - ipd / 2) < 0.006]
    heights = np.arange(0.02, 0.09, 0.005)
    front = np.array([strip[np.abs(strip[:, 1] - h) < 0.0025, 0].max(initial=-1.0) for h in heights])
    y = heights[np.argmin(np.where(front > 0, front, np.inf))]
    brow = strip[(strip[:, 1] > y) & (strip[:, 1] < y + 0.03), 0].max()
    cheek = strip[(strip[:, 1] < y) & (strip[:, 1] > y - 0.03), 0].max()
    return np.array([(brow + cheek) / 2 - EYE_RADIUS_M, y, ipd / 2])


def add_eyes(spec: mujoco.MjSpec, ref: Reference, config: BodyConfig) -> None:
    """Add the ``head_eyes`` site, both eye bodies, their joints and position servos."""
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, EYE_IN_H.ravel())
    centre = eye_centre(ref, config.ipd)
    head = spec.body("head")
    head_origin = ref.body_h("head")
    head.add_site(name="head_eyes", pos=list(centre * [1, 1, 0] - head_origin), quat=list(quat),
                  size=[0.004, 0, 0], group=3)
    inertia = 0.4 * EYE_MASS_KG * EYE_RADIUS_M ** 2
    # Critical damping of the servo, as joint damping (implicit in MuJoCo's Euler integrator),
    # for the globe's own inertia: the joints get no armature (myo_sim's default class gives
    # every joint 0.01 kg m², 20,000 times the globe's, which made a 20° saccade take seconds).
    damping = 2.0 * np.sqrt(config.eye_kp * inertia)
    to_unit = (lambda d: d) if spec.compiler.degree else np.radians
    for side in SIDES:
        sign = -1.0 if side == "left" else 1.0  # the left eye is on the head's -z (its left)
        body = head.add_body(name=f"eye_{side}", pos=list(centre * [1, 1, sign] - head_origin), quat=list(quat))
        body.explicitinertial = True
        body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]   # the globe's centre, on both axes
        body.mass = EYE_MASS_KG
        body.inertia = [inertia] * 3
        for angle, axis, rng in (("theta", (0, 1, 0), EYE_THETA_RANGE), ("phi", (-1, 0, 0), EYE_PHI_RANGE)):
            joint = f"eye_{side}_{angle}"
            body.add_joint(name=joint, type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(axis),
                           range=[float(to_unit(rng[0])), float(to_unit(rng[1]))],
                           limited=mujoco.mjtLimited.mjLIMITED_TRUE, damping=[damping, 0, 0], armature=0.0)
            spec.add_actuator(name=joint, trntype=mujoco.mjtTrn.mjTRN_JOINT, target=joint,
                              gaintype=mujoco.mjtGain.mjGAIN_FIXED, biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                              gainprm=[config.eye_kp] + [0.0] * 9, biasprm=[0.0, -config.eye_kp] + [0.0] * 8,
                              ctrlrange=[np.radians(rng[0]), np.radians(rng[1])],
                              ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE)
        body.add_geom(name=f"eye_{side}_globe", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[EYE_RADIUS_M, 0, 0],
                      rgba=[0.95, 0.95, 0.93, 1], contype=0, conaffinity=0, group=0, mass=0)
