"""Named muscle groups and the part every body and geom belongs to.

Parts follow the kinematic tree: a body belongs to the part of its nearest ancestor (itself
included) listed in :data:`PART_ROOTS`; everything else in myo_sim's tree is the immobilised
torso (pelvis, spine, thorax, the neck attachment). A muscle belongs to the limb its tendon
touches (a path site on an arm or leg body; myo_sim's thorax-to-humerus muscles are arm muscles),
a neck muscle to the neck, the rest to the torso.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from ..errors import BiolabError

PARTS = ("torso", "head", "neck", "left_arm", "right_arm", "left_leg", "right_leg", "eye_left",
         "eye_right", "stool", "floor", "ball", "cannon")
GROUPS = ("neck", "left_arm", "right_arm", "left_leg", "right_leg", "torso")
#: The four limbs: the complexes that reach, kick and intercept (an end effector each).
LIMBS = ("left_arm", "right_arm", "left_leg", "right_leg")


def check_limb(name: str, who: str) -> str:
    """``name`` if it is one of :data:`LIMBS`, else a one-line error that ``who`` raises."""
    if name not in LIMBS:
        raise BiolabError(f"{who}: {name!r} is not a limb; choose one of {', '.join(LIMBS)}")
    return name
PART_ROOTS = {"myoarm_l_root": "left_arm", "myoarm_r_root": "right_arm", "femur_l": "left_leg",
              "femur_r": "right_leg", "head": "head", "eye_left": "eye_left", "eye_right": "eye_right",
              "stool": "stool", "cannon": "cannon", **{f"neck_C{k}": "neck" for k in range(1, 8)}}
#: End effector of each group: a site (added at assembly) and where it sits.
END_EFFECTORS = {"left_arm": "left_hand", "right_arm": "right_hand", "left_leg": "left_foot",
                 "right_leg": "right_foot", "neck": "head_eyes", "torso": None}


@dataclass(frozen=True)
class MuscleGroup:
    """A named, addressable group of muscles.

    Parameters
    ----------
    name:
        One of ``neck``, ``left_arm``, ``right_arm``, ``left_leg``, ``right_leg``, ``torso``.
    actuators:
        Actuator ids of its muscles (index ``data.ctrl`` / ``data.act`` with them).
    joints:
        Joint ids it moves (empty for the immobilised torso).
    tendons:
        Tendon ids of its muscles.
    end_effector:
        Site name of the end effector (hand, foot; the head's eye midpoint for the neck), or None.
    end_effector_site, end_effector_body:
        Its site and body ids (-1 when there is none).
    """

    name: str
    actuators: np.ndarray
    joints: np.ndarray
    tendons: np.ndarray
    end_effector: str | None
    end_effector_site: int
    end_effector_body: int

    def __len__(self) -> int:
        return len(self.actuators)

    def muscle_names(self, model: mujoco.MjModel) -> list[str]:
        """Names of the group's muscles."""
        return [model.actuator(a).name for a in self.actuators]


def body_parts(model: mujoco.MjModel) -> list[str]:
    """The part of every body (length ``model.nbody``; the world body is the floor's)."""
    parts = ["floor"]
    for b in range(1, model.nbody):
        name = model.body(b).name
        if name in PART_ROOTS:
            parts.append(PART_ROOTS[name])
        elif name.startswith("ball_"):
            parts.append("ball")
        else:
            parent = model.body_parentid[b]
            parts.append(parts[parent] if parent else "torso")
    return parts


def geom_parts(model: mujoco.MjModel) -> list[str]:
    """The part of every geom (length ``model.ngeom``), from :data:`PARTS`."""
    bparts = body_parts(model)
    return [bparts[model.geom_bodyid[g]] for g in range(model.ngeom)]


def muscle_groups(model: mujoco.MjModel, neck_actuators) -> dict[str, MuscleGroup]:
    """Build every group of :data:`GROUPS` from the compiled model."""
    bparts = body_parts(model)
    neck = set(int(a) for a in neck_actuators)
    members = {g: [] for g in GROUPS}
    for a in range(model.nu):
        if model.actuator_dyntype[a] != mujoco.mjtDyn.mjDYN_MUSCLE:
            continue
        if a in neck:
            members["neck"].append(a)
            continue
        tendon = model.actuator_trnid[a, 0]
        touched = {bparts[model.site_bodyid[model.wrap_objid[w]]]
                   for w in range(model.tendon_adr[tendon], model.tendon_adr[tendon] + model.tendon_num[tendon])
                   if model.wrap_type[w] == mujoco.mjtWrap.mjWRAP_SITE}
        limbs = touched & {"left_arm", "right_arm", "left_leg", "right_leg"}
        if len(limbs) > 1:
            raise RuntimeError(f"muscle {model.actuator(a).name} spans two limbs {sorted(limbs)}")
        members[limbs.pop() if limbs else "torso"].append(a)
    groups = {}
    for name, acts in members.items():
        acts = np.array(acts, dtype=int)
        # the torso's joints were removed by the immobilisation: it has none
        joints = np.array([j for j in range(model.njnt) if bparts[model.jnt_bodyid[j]] == name], dtype=int)
        site = END_EFFECTORS[name]
        sid = model.site(site).id if site else -1
        groups[name] = MuscleGroup(name, acts, joints, model.actuator_trnid[acts, 0].astype(int), site, sid,
                                   int(model.site_bodyid[sid]) if site else -1)
    return groups


def check_group(name: str) -> str:
    """Validate a group name (one line listing the known ones)."""
    if name not in GROUPS:
        raise BiolabError(f"body: unknown muscle group {name!r}; known: {', '.join(GROUPS)}")
    return name
