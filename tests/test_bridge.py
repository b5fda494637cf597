"""The scene bridge MuJoCo → Mitsuba against MuJoCo's own ray casting.

* **Oracle: ``mujoco.mj_ray``/``mj_multiRay``.** Along each photoreceptor's chief ray (the
  rendered OpticNerve's origins and directions) MuJoCo says which geom the ray meets first,
  ignoring the eyes' globes; the photoreceptors whose ray meets the left arm must be exactly
  those whose ONV colour has the left arm's chromaticity (lighting is white, so a diffuse
  surface's colour is its albedo's chromaticity whatever its shading).
* **Poses follow the simulation**: after moving the arm and the ball (``mj_forward``) the same
  agreement holds at the new pose, and the ONV changed.
* **Kernel reuse**: new poses and activations run the compiled kernels again.

The scene is a small seated figure built from MuJoCo primitives (capsules, spheres, box,
cylinder, plane) with the contract's part names; its eye bodies are framed in biolab's eye
convention (+z gaze, +y up, +x the eye's left), so their MuJoCo pose *is* the Eye's pose.
"""

from __future__ import annotations

import numpy as np
import pytest

import biolab
from biolab.errors import BiolabError

import mujoco  # noqa: E402 - a hard dependency: a missing mujoco must fail, not skip

# Facing +x, z up, so the figure's left is +y. The eye bodies' axes: x = world +y (the eye's
# left), y = world +z (up), hence z = world +x (the gaze).
FIGURE = """
<mujoco>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 1" rgba=".5 .5 .5 1"/>
    <geom name="stool" type="cylinder" pos="0 0 0.25" size="0.2 0.25"/>
    <body name="torso" pos="0 0 0.5">
      <site name="deltoid_origin" pos="0.02 0.16 0.52"/>
      <geom name="torso" type="capsule" fromto="0 0 0.1 0 0 0.5" size="0.13"/>
      <geom name="hips" type="box" pos="0 0 0.05" size="0.12 0.16 0.06"/>
      <body name="head" pos="0 0 0.75">
        <geom name="skull" type="ellipsoid" pos="-0.1 0 0" size="0.07 0.075 0.09"/>
        <body name="eye_left" pos="0 0.0315 0" xyaxes="0 1 0 0 0 1">
          <geom name="eye_left" type="sphere" size="0.012"/>
        </body>
        <body name="eye_right" pos="0 -0.0315 0" xyaxes="0 1 0 0 0 1">
          <geom name="eye_right" type="sphere" size="0.012"/>
        </body>
      </body>
      <body name="upper_arm_left" pos="0 0.2 0.45">
        <joint name="shoulder_left" type="hinge" axis="0 1 0"/>
        <site name="deltoid_insertion" pos="0.04 0 -0.12"/>
        <geom name="upper_arm_left" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.04"/>
        <body name="forearm_left" pos="0 0 -0.28">
          <joint name="elbow_left" type="hinge" axis="0 1 0"/>
          <geom name="forearm_left" type="capsule" fromto="0 0 0 0 0 -0.25" size="0.035"/>
          <geom name="hand_left" type="sphere" pos="0 0 -0.29" size="0.05"/>
        </body>
      </body>
      <body name="upper_arm_right" pos="0 -0.2 0.45">
        <joint name="shoulder_right" type="hinge" axis="0 1 0"/>
        <geom name="upper_arm_right" type="capsule" fromto="0 0 0 0 0 -0.28" size="0.04"/>
      </body>
      <geom name="thigh_left" type="capsule" fromto="0 0.09 0 0.4 0.09 0" size="0.06"/>
      <geom name="thigh_right" type="capsule" fromto="0 -0.09 0 0.4 -0.09 0" size="0.06"/>
      <geom name="wrap" type="cylinder" size="0.05 0.1" group="3" contype="0" conaffinity="0"/>
    </body>
    <body name="ball" pos="0.8 0.3 1.1">
      <freejoint/>
      <geom name="ball" type="sphere" size="0.06"/>
    </body>
  </worldbody>
  <tendon>
    <spatial name="deltoid"><site site="deltoid_origin"/><site site="deltoid_insertion"/></spatial>
  </tendon>
  <actuator>
    <muscle name="deltoid" tendon="deltoid"/>
  </actuator>
</mujoco>
"""
PARTS = {"floor": "floor", "stool": "stool", "torso": "torso", "hips": "torso", "skull": "head",
         "eye_left": "eye_left", "eye_right": "eye_right", "upper_arm_left": "left_arm",
         "forearm_left": "left_arm", "hand_left": "left_arm", "upper_arm_right": "right_arm",
         "thigh_left": "left_leg", "thigh_right": "right_leg", "wrap": "torso", "ball": "ball"}
AGREEMENT = 0.995  # photoreceptors on which the ONV and MuJoCo's ray casting agree
SPP = 64  # averages the light samples (no pixel stays unlit); the pinhole traces one ray per photoreceptor


def figure():
    model = mujoco.MjModel.from_xml_string(FIGURE)
    data = mujoco.MjData(model)
    parts = [PARTS[model.geom(i).name] for i in range(model.ngeom)]
    return model, data, parts


def eyes(model, data, **eye):
    """biolab Eyes at the MuJoCo eye bodies' poses (their frames follow biolab's convention)."""
    out = []
    for side in ("left", "right"):
        b = model.body(f"eye_{side}").id
        pose = np.eye(4)
        pose[:3, :3], pose[:3, 3] = data.xmat[b].reshape(3, 3), data.xpos[b]
        out.append(biolab.Eye(side=side, head=pose, **eye))
    return out


def raise_arm(model, data, shoulder_deg, elbow_deg=0.0, ball=(0.8, 0.3, 1.1)):
    """Raise the left arm forwards (towards the gaze) and place the ball; mj_forward."""
    data.qpos[model.joint("shoulder_left").qposadr[0]] = -np.radians(shoulder_deg)
    data.qpos[model.joint("elbow_left").qposadr[0]] = -np.radians(elbow_deg)
    adr = model.joint(model.body("ball").jntadr[0]).qposadr[0]
    data.qpos[adr:adr + 3] = ball
    mujoco.mj_forward(model, data)


def mujoco_hits(model, data, origins, directions, allowed, groups=(0, 1, 2), clear=()):
    """Geom met first by each ray according to ``mj_ray`` (-1: none), among ``allowed`` geoms.

    A ray that meets a geom the bridge leaves out (an eye's globe) is cast again from where it
    met it, excluding that geom's body; so is a hit inside one of the ``clear`` spheres
    (centre, radius): the eyes' globes, which the bridge keeps free of their head's meshes.
    """
    geomgroup = np.zeros(6, np.uint8)
    geomgroup[list(groups)] = 1
    allowed = set(int(g) for g in allowed)
    gid = np.zeros(1, np.int32)
    out = np.full(len(origins), -1, np.int32)
    for i, (o, d) in enumerate(zip(np.asarray(origins, float), np.asarray(directions, float))):
        start, exclude = o, -1
        for _ in range(16):
            t = mujoco.mj_ray(model, data, start, d, geomgroup, 1, exclude, gid)
            if t < 0:
                break
            point = start + t * d
            if int(gid[0]) not in allowed:
                start, exclude = point, int(model.geom_bodyid[gid[0]])
            elif any(np.linalg.norm(point - c) < r for c, r in clear):
                start = point + 1e-6 * d
            else:
                out[i] = int(gid[0])
                break
    return out


def clear_spheres(scene):
    """The globes of the hidden eye geoms, as the bridge carves them (centre, radius)."""
    from biolab.bridge.scene import CARVE_MARGIN

    model, data = scene.model, scene.data
    hidden = [g for g in range(model.ngeom) if scene.parts[g] in scene.config["hidden_parts"]]
    return [(data.geom_xpos[g].copy(), model.geom_rbound[g] + CARVE_MARGIN) for g in hidden]


def arm_colored(colors, part="left_arm", tol=0.03):
    """Photoreceptors whose colour has the part's chromaticity (black ones have none)."""
    from biolab.bridge.colors import part_color

    c = np.asarray(colors, float)
    total = c.sum(axis=1)
    ref = np.asarray(part_color(part))
    chroma = c / np.maximum(total, 1e-12)[:, None]
    return (total > 1e-6) & (np.abs(chroma - ref / ref.sum()).max(axis=1) < tol)


def agreement(scene, onv, view, part="left_arm", edge_deg=1.0):
    """Arm-coloured photoreceptors versus MuJoCo's arm hits in one view.

    Returns a dict: ``agree`` (fraction of photoreceptors where both say the same), ``hits``
    (photoreceptors whose ray meets the part), ``colored`` and ``off_edge``: disagreements whose
    ray is not within ``edge_deg`` of a silhouette (MuJoCo meets the same part along eight rays
    tilted by that angle around it). Tessellation and decimation move silhouettes by less
    than that, so every disagreement must be at an edge.
    """
    model, data = scene.model, scene.data
    o, d = onv.origins[view], onv.directions[view]
    parts = np.asarray(scene.parts, dtype=object)
    seen = lambda geom: (geom >= 0) & (parts[np.maximum(geom, 0)] == part)
    clear = clear_spheres(scene)
    hit = seen(mujoco_hits(model, data, o, d, scene.geoms, clear=clear))
    colored = arm_colored(onv.colors(view), part)
    wrong = np.flatnonzero(hit != colored)
    off_edge = 0
    if wrong.size:
        u = np.cross(d[wrong], [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        w = np.cross(d[wrong], u)
        t = np.radians(edge_deg)
        tilted = [np.cos(t) * d[wrong] + np.sin(t) * (np.cos(a) * u + np.sin(a) * w)
                  for a in np.linspace(0, 2 * np.pi, 8, endpoint=False)]
        near = np.stack([seen(mujoco_hits(model, data, o[wrong], r, scene.geoms, clear=clear))
                         for r in tilted])
        off_edge = int((near == hit[wrong]).all(axis=0).sum())
    return dict(agree=float((hit == colored).mean()), hits=int(hit.sum()), colored=int(colored.sum()),
                wrong=int(wrong.size), off_edge=off_edge)


def check(result, min_hits):
    assert result["hits"] >= min_hits, result
    assert result["agree"] >= AGREEMENT and result["off_edge"] == 0, result


@pytest.fixture(scope="module")
def scene(rgb_module):
    from biolab.bridge import BodyScene

    model, data, parts = figure()
    mujoco.mj_forward(model, data)
    return BodyScene(model, data, parts)


def test_the_raised_arm_is_seen_where_mujoco_rays_meet_it(scene):
    model, data = scene.model, scene.data
    raise_arm(model, data, shoulder_deg=90, elbow_deg=90)
    onv = scene.render(eyes(model, data, phi=-10), spp=SPP)
    check(agreement(scene, onv, 0), min_hits=60)    # the left eye
    check(agreement(scene, onv, 1), min_hits=30)    # the right eye sees it too, further off


def test_poses_follow_the_simulation(scene):
    model, data = scene.model, scene.data
    raise_arm(model, data, shoulder_deg=0)                # arm down: at the field's edge
    onv_down = scene.render(eyes(model, data, phi=-10), spp=SPP)
    down = agreement(scene, onv_down, 0)
    check(down, min_hits=0)
    check(agreement(scene, onv_down, 0, part="ball"), min_hits=1)
    raise_arm(model, data, shoulder_deg=60, elbow_deg=100, ball=(0.45, 0.1, 1.25))
    onv_up = scene.render(eyes(model, data, phi=-10), spp=SPP)
    up = agreement(scene, onv_up, 0)
    check(up, min_hits=down["hits"] + 30)
    # The ball moved in front of the eyes: the ONV follows it too.
    check(agreement(scene, onv_up, 0, part="ball"), min_hits=100)


def test_a_frozen_render_of_the_moving_body_equals_a_traced_one(scene):
    """The bridge rebuilds the BVH of the moved mesh every frame; its renderer's frozen render
    replays with it (RetinaRenderer.frozen): the same ONVs as mi.render traced afresh, to the bit.
    New part colours (set_activation, a mesh attribute the replay does not follow: without
    record_again this read freed memory within a few frames, NaNs and 1e31) record again."""
    model, data = scene.model, scene.data
    rng = np.random.default_rng(3)
    renderer = scene.renderer(eyes(model, data, phi=-10), SPP)
    assert renderer.frozen
    for k in range(12):
        raise_arm(model, data, shoulder_deg=rng.uniform(0, 60), elbow_deg=rng.uniform(0, 100),
                  ball=(0.45, 0.1, rng.uniform(0.9, 1.3)))
        scene.sync()
        if k % 2:
            scene.set_activation({"left_arm": float(rng.uniform()), "torso": float(rng.uniform())})
        renderer = scene.renderer(eyes(model, data, phi=-10), SPP)
        frozen = renderer.render(seed=k).onv
        renderer.frozen = False
        traced = renderer.render(seed=k).onv
        renderer.frozen = True
        assert np.array_equal(frozen, traced), k
        assert k == 0 or not np.array_equal(frozen, previous)
        previous = frozen
    scene.set_activation(None)


def test_eye_globes_do_not_occlude_and_groups_are_respected(scene):
    parts = np.asarray(scene.parts, dtype=object)
    shown = set(parts[scene.geoms])
    assert not shown & {"eye_left", "eye_right"}
    assert scene.model.geom("wrap").id not in scene.geoms      # group 3: not visible
    assert scene.model.geom("floor").id in scene.geoms


def _kernels():
    import drjit as dr

    return [k for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT]


def test_new_poses_and_activations_reuse_the_kernels(scene):
    import drjit as dr

    model, data = scene.model, scene.data
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        raise_arm(model, data, 30)
        scene.set_activation({"left_arm": 0.2})
        scene.render(eyes(model, data, phi=-10), spp=1)
        raise_arm(model, data, 40)
        scene.set_activation({"left_arm": 0.4})
        dr.kernel_history()  # empties the history
        first = scene.render(eyes(model, data, phi=-20), spp=1)
        seen = {k["hash"] for k in _kernels()}
        assert seen
        for angle, act in ((60, 0.7), (90, 1.0)):
            raise_arm(model, data, angle)
            scene.set_activation({"left_arm": act})
            moved = scene.render(eyes(model, data, theta=5, phi=-30), spp=1)
            new = [k for k in _kernels() if k["hash"] not in seen]
            assert not new, f"{len(new)} kernels compiled anew, sizes {[k['size'] for k in new]}"
        assert not np.array_equal(first.onv, moved.onv)
        # An unchanged simulation does not even re-pose the mesh.
        assert scene.sync() is False
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
        scene.set_activation(None)


def test_activation_scales_the_part_colour(scene):
    from biolab.bridge.colors import DIM, part_color

    model, data = scene.model, scene.data
    raise_arm(model, data, 80, 20)
    view = eyes(model, data, phi=-25)
    full = scene.render(view, spp=SPP, seed=3)
    arm = arm_colored(full.colors(0))
    scene.set_activation({"left_arm": 0.0})
    try:
        dim = scene.render(view, spp=SPP, seed=3)
    finally:
        scene.set_activation(None)
    # Same rays, same samples: the arm's radiance scales by exactly DIM, the rest is unchanged.
    np.testing.assert_allclose(dim.colors(0)[arm], DIM * full.colors(0)[arm], rtol=1e-4, atol=1e-7)
    np.testing.assert_allclose(dim.colors(0)[~arm], full.colors(0)[~arm], rtol=1e-5, atol=1e-7)
    assert np.allclose(scene.geom_colors[scene.parts[scene.geoms] == "torso"][0], part_color("torso"))


def test_bad_input_is_one_line(rgb_module):
    from biolab.bridge import BodyScene

    model, data, parts = figure()
    with pytest.raises(BiolabError, match="geom_parts"):
        BodyScene(model, data, parts[:-1])
    with pytest.raises(BiolabError, match="unknown setting"):
        BodyScene(model, data, parts, triangles=5)
    with pytest.raises(BiolabError, match="mesh_triangles"):
        BodyScene(model, data, parts, mesh_triangles=-1)
    scene = BodyScene(model, data, parts)
    with pytest.raises(BiolabError, match="activation names parts"):
        scene.set_activation({"tail": 1.0})
    data.qpos[:] = np.nan
    mujoco.mj_forward(model, data)
    with pytest.raises(BiolabError, match="not finite"):
        scene.sync()


def test_muscles_are_drawn_along_their_tendons_by_group_and_activation(rgb_module, monkeypatch):
    from biolab.bridge import BodyScene
    from biolab.bridge.colors import brightness, part_color
    from biolab.bridge.picture import (actuator_parts, activations, external_view, muscle_tubes,
                                       part_activations)

    model, data, parts = figure()
    data.act[:] = 0.6
    raise_arm(model, data, 40)
    muscle_parts = actuator_parts(model, parts)
    assert muscle_parts == ["left_arm"]                       # inserts on the upper arm
    np.testing.assert_allclose(activations(model, data), [0.6])
    assert part_activations(model, data, muscle_parts) == {"left_arm": pytest.approx(0.6)}
    verts, faces, colors = muscle_tubes(model, data, muscle_parts, radius=0.005)
    a = data.site_xpos[model.site("deltoid_origin").id]
    b = data.site_xpos[model.site("deltoid_insertion").id]
    # Every tube vertex lies on the cylinder of radius 5 mm around origin → insertion.
    axis = (b - a) / np.linalg.norm(b - a)
    rel = verts - a
    along = rel @ axis
    np.testing.assert_allclose(np.linalg.norm(rel - along[:, None] * axis, axis=1), 0.005, rtol=1e-6)
    assert along.min() == pytest.approx(0, abs=1e-9) and along.max() == pytest.approx(np.linalg.norm(b - a))
    np.testing.assert_allclose(colors, np.broadcast_to(np.asarray(part_color("left_arm")) * brightness(0.6),
                                                       colors.shape))
    assert faces.max() < len(verts)
    scene = BodyScene(model, data, parts)
    image = external_view(scene, eyes(model, data), size=(48, 32), spp=2)
    assert image.shape == (32, 48, 3) and np.isfinite(image).all() and image.max() > 0
    # a Ctrl-C during the picture (a cannon run's video) stops the run as an interrupt
    import mitsuba as mi
    from conftest import interrupted_inside_drjit

    monkeypatch.setattr(mi, "render", interrupted_inside_drjit)
    with pytest.raises(KeyboardInterrupt):
        external_view(scene, eyes(model, data), size=(48, 32), spp=2)
