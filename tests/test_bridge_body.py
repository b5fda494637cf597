"""The bridge on the whole seated body (biolab.body): the left arm raised into the eyes' view.

Oracle: MuJoCo's ``mj_ray`` on the model's own full-resolution meshes (see test_bridge.py for
the method). At full resolution the ONV and MuJoCo must agree on essentially every
photoreceptor; with the shipped decimation (``DEFAULTS["mesh_triangles"]``) on at least
:data:`AGREEMENT_DECIMATED` of them, every disagreement within :data:`EDGE_DEG` of a silhouette
(decimation moves a silhouette by up to about a centimetre, ~2-3° at arm's length).
"""

from __future__ import annotations

import numpy as np
import pytest

from test_bridge import SPP, agreement

import mujoco  # noqa: E402 - a hard dependency: a missing mujoco must fail, not skip

AGREEMENT_FULL = 0.999
AGREEMENT_DECIMATED = 0.99
EDGE_DEG = 3.0
#: The left arm lifted forwards and across, the forearm bent up: in both eyes' lower left field.
REACH = dict(shoulder_elv_l=100, elv_angle_l=70, elbow_flexion_l=90)


@pytest.fixture(scope="module")
def body(rgb_module):
    from biolab.body import build_body

    return build_body()


def pose(body, **degrees):
    body.reset()
    for joint, value in degrees.items():
        body.data.qpos[body.model.joint(joint).qposadr[0]] = np.radians(value)
    mujoco.mj_forward(body.model, body.data)


def test_full_resolution_meshes_agree_with_mj_ray(body):
    from biolab.bridge import BodyScene

    pose(body, **REACH)
    scene = BodyScene(body.model, body.data, body.geom_parts, mesh_triangles=None)
    onv = scene.render(body.eyes(), spp=SPP)
    for view in (0, 1):
        result = agreement(scene, onv, view, edge_deg=0.5)
        assert result["hits"] >= 50, result
        assert result["agree"] >= AGREEMENT_FULL and result["off_edge"] == 0, result


def test_decimated_body_agrees_with_mj_ray_and_follows_the_arm(body):
    from biolab.bridge import BodyScene

    pose(body)                                       # seated, arms down
    scene = BodyScene(body.model, body.data, body.geom_parts)
    down = [agreement(scene, scene.render(body.eyes(), spp=SPP), v, edge_deg=EDGE_DEG) for v in (0, 1)]
    pose(body, **REACH)
    onv = scene.render(body.eyes(), spp=SPP)
    for view in (0, 1):
        result = agreement(scene, onv, view, edge_deg=EDGE_DEG)
        assert result["hits"] >= max(50, down[view]["hits"] + 40), (result, down[view])
        assert result["agree"] >= AGREEMENT_DECIMATED and result["off_edge"] == 0, result
    for result in down:
        assert result["agree"] >= AGREEMENT_DECIMATED and result["off_edge"] == 0, result


def test_fewer_drjit_workers_render_the_same_onvs_and_the_pool_is_restored(body):
    """The cannon loop renders on one Dr.Jit worker (``biolab.backend.drjit_threads``): the same
    ONVs bit for bit as on the default pool, every pose re-synced, and the pool's size back after."""
    import drjit as dr

    from biolab.backend import drjit_threads
    from biolab.bridge import BodyScene

    scene = BodyScene(body.model, body.data, body.geom_parts)
    before = dr.thread_count()

    def views():
        out = []
        for k, joints in enumerate(({}, REACH)):
            pose(body, **joints)
            out.append(scene.render(body.eyes(), spp=2, seed=k).onv)
        return np.stack(out)

    plain = views()
    with drjit_threads(1):
        assert dr.thread_count() == 1
        fewer = views()
    assert dr.thread_count() == before
    np.testing.assert_array_equal(fewer, plain)
    assert (plain > 0).mean() > 0.5


def test_the_eyes_globes_are_free(body):
    from biolab.bridge import BodyScene
    from biolab.bridge.geometry import faces_near

    pose(body)
    scene = BodyScene(body.model, body.data, body.geom_parts)
    model, data, gm = body.model, body.data, scene.meshes
    assert not {"eye_left", "eye_right"} & set(scene.parts[scene.geoms])
    world = gm.world_vertices(data.geom_xpos, data.geom_xmat)
    for side in ("left", "right"):
        globe = next(g for g in range(model.ngeom) if body.geom_parts[g] == f"eye_{side}")
        near = faces_near(world, gm.faces, data.geom_xpos[globe], model.geom_rbound[globe])
        assert not near.any(), f"{near.sum()} triangles inside the {side} eye's globe"
        # The eye's pose in the render is MuJoCo's eye body pose (the Body contract).
        eye = body.eyes()[0 if side == "left" else 1]
        np.testing.assert_allclose(eye.to_world()[:3, 3], data.geom_xpos[globe], atol=1e-9)


def test_cli_body_writes_the_picture_and_both_onvs(tmp_path, capsys):
    from biolab.cli import main

    png, onv = tmp_path / "body.png", tmp_path / "onv.npz"
    status = main(["body", "--png", str(png), "--pose", "shoulder_elv_l=100", "--pose", "elbow_flexion_l=90",
                   "--activation", "left_arm=0.9", "--size", "64,48", "--view-spp", "2", "--spp", "1",
                   "--onv", str(onv)])
    assert status == 0, capsys.readouterr().err
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    for side in ("left", "right"):
        saved = np.load(tmp_path / f"onv_{side}.npz")
        assert saved["onv"].shape == (3 * 3600,) and str(saved["eye"]) == side


@pytest.mark.parametrize("args, needle", [
    (["--pose", "no_such_joint=10"], "no joint 'no_such_joint'"),   # found once the body is built
    (["--activation", "left_arm=2"], "lies in [0, 1]"),
    (["--pose", "shoulder_elv_l"], "must look like NAME=NUMBER"),
])
def test_cli_body_bad_input_is_one_line(tmp_path, args, needle):
    from conftest import assert_one_line_error, run_biolab

    assert_one_line_error(run_biolab("body", "--png", tmp_path / "x.png", *args, timeout=300), needle)
