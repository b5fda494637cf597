"""Postures and targets a complex can actually reach.

myo_sim couples joints by polynomial joint equalities (the scapula and clavicle follow the
humerus, the patella the knee): a posture that sets the independent joints must set the coupled
ones from those polynomials, or it is one the body can never take (and a hand position computed
from it is not a reachable target).
"""

from __future__ import annotations

import weakref

import mujoco
import numpy as np

from ..errors import BiolabError


def satisfy_joint_equalities(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Set every joint coupled by an active joint equality from its driver, then ``mj_forward``.

    MuJoCo's joint equality is ``q1 - q1_ref = c0 + c1 Δ + c2 Δ² + c3 Δ³ + c4 Δ⁴`` with
    ``Δ = q2 - q2_ref`` (``ref`` = ``qpos0``). All couplings are evaluated at once (Horner's
    rule on arrays, as ``numpy.polyval`` computes it); chains (a driver that is itself coupled)
    settle by repeating the pass until nothing changes.
    """
    eq, coupled, driver, coef = _joint_equalities(model)
    on = data.eq_active[eq].astype(bool)
    coupled, driver, coef = coupled[on], driver[on], coef[on]
    for _ in range(len(coupled) + 1):
        x = data.qpos[driver] - model.qpos0[driver]
        value = np.zeros_like(x)
        for c in coef.T:
            value = value * x + c
        value += model.qpos0[coupled]
        if np.array_equal(value, data.qpos[coupled]):
            break
        data.qpos[coupled] = value
    mujoco.mj_forward(model, data)


#: Per model: its joint equalities' ids, coupled and driver qpos addresses, and polynomial
#: coefficients (highest power first); sampling postures calls this thousands of times.
_EQUALITIES: "weakref.WeakKeyDictionary[mujoco.MjModel, tuple]" = weakref.WeakKeyDictionary()


def _joint_equalities(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    if model not in _EQUALITIES:
        eq = np.array([e for e in range(model.neq)
                       if int(model.eq_type[e]) == int(mujoco.mjtEq.mjEQ_JOINT) and model.eq_obj2id[e] >= 0], dtype=int)
        _EQUALITIES[model] = (eq, model.jnt_qposadr[model.eq_obj1id[eq]], model.jnt_qposadr[model.eq_obj2id[eq]],
                              model.eq_data[eq, 4::-1].copy())
    return _EQUALITIES[model]


def in_contact(model: mujoco.MjModel, data: mujoco.MjData, joints) -> bool:
    """Whether any body moved by ``joints`` touches another body (after ``mj_forward``)."""
    moved = moved_bodies(model, joints)
    if not data.ncon:
        return False
    return bool(moved[model.geom_bodyid[data.contact.geom[:data.ncon]]].any())


def moved_bodies(model: mujoco.MjModel, joints) -> np.ndarray:
    """(nbody,) whether ``joints`` move each body: their bodies and every body below them in the tree."""
    moved = np.zeros(model.nbody, bool)
    moved[model.jnt_bodyid[np.asarray(joints, dtype=int)]] = True
    # MuJoCo numbers a body after its parent, so one pass in order reaches every descendant.
    for b in range(1, model.nbody):
        moved[b] |= moved[model.body_parentid[b]]
    return moved


def sample_posture(model: mujoco.MjModel, data: mujoco.MjData, joints, rng: np.random.Generator,
                   span: tuple[float, float] = (0.3, 0.7), clear: bool = True,
                   attempts: int = 100) -> None:
    """Draw a posture of ``joints`` uniformly within the middle ``span`` of each joint's range.

    Joints driven by an equality follow their drivers (:func:`satisfy_joint_equalities`);
    unlimited joints keep their value. With ``clear``, postures in which the moved bodies touch
    anything (a heel in the floor, a thigh in the stool) are drawn again, up to ``attempts``
    times. ``mj_forward`` has run when this returns.
    """
    lo_f, hi_f = span
    hinge = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    start = data.qpos.copy()
    for _ in range(attempts):
        data.qpos[:] = start
        for j in np.asarray(joints, dtype=int):
            if model.jnt_limited[j] and int(model.jnt_type[j]) in hinge:
                lo, hi = model.jnt_range[j]
                data.qpos[model.jnt_qposadr[j]] = lo + rng.uniform(lo_f, hi_f) * (hi - lo)
        satisfy_joint_equalities(model, data)
        if not (clear and in_contact(model, data, joints)):
            return
    raise BiolabError(f"no posture clear of contacts in {attempts} draws; widen span or pass clear=False")
