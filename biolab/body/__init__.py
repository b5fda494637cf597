"""The body: a seated musculoskeletal human with a muscled cervical spine and two eyes (MuJoCo).

Built in code with MjSpec from myo_sim's ``myofullbody`` (416 Hill-type muscles)::

    from biolab.body import build_body
    body = build_body()                 # defaults in biolab.body.defaults.BodyConfig
    body.group("left_arm").actuators    # its muscles' actuator ids
    body.data.ctrl[body.group("neck").actuators] = body.neck_tone()
    body.step(500)
    left, right = body.eyes()           # biolab.eye.Eye at the MuJoCo eye poses
    body.cannon.fire(8.0, target=body.data.site_xpos[body.group("left_arm").end_effector_site])

Modules: :mod:`.defaults` (every default), :mod:`.assembly` (the build order), :mod:`.posture`
(immobilisation, stool, seated pose), :mod:`.cervical` (vertebrae), :mod:`.neck_muscles`
(procedural musculature), :mod:`.eyes`, :mod:`.groups` (muscle groups, geom parts),
:mod:`.cannon`, :mod:`.body` (the :class:`Body`).
"""

from .assembly import build_body
from .body import Body
from .cannon import Ball, Cannon  # noqa: E402
from .defaults import BodyConfig  # noqa: E402
from .groups import GROUPS, LIMBS, PARTS, MuscleGroup, check_limb  # noqa: E402

__all__ = ["build_body", "Body", "BodyConfig", "Cannon", "Ball", "MuscleGroup", "GROUPS", "LIMBS", "PARTS", "check_limb"]
