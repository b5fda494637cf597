"""The scene bridge: milliseconds per vision frame, pose sync plus both retinas, whole body.

What is measured
----------------
A vision frame is what the control loop pays to see: the simulation has moved
(``mj_forward``, not timed), the bridge poses the Mitsuba scene from MuJoCo's geom poses and
both retinas (3,600 photoreceptors each, ``spp`` samples, one ray per photoreceptor: the
pinhole) render into an :class:`~biolab.render.OpticNerve` (ONVs and chief rays in numpy).
Every frame has new joint angles (a smooth, deterministic wave over every joint), so every
frame re-poses every geom.

Variants, in the same process, interleaved round by round (medians):

* ``naive``: every frame a new Mitsuba scene of one mesh per visible geom at full resolution,
  vertices posed in numpy, loaded with ``mi.load_dict`` and rendered by the same sensor;
* ``full_mesh``: the bridge at full resolution (MuJoCo's meshes, no decimation);
* ``top_level``: the bridge's decimated mesh in the scene's top-level BVH (``nested_bvh=False``);
* ``bridge``: the bridge as shipped (:data:`biolab.bridge.DEFAULTS`: decimated to a triangle
  budget, one mesh in a nested BVH, one pose kernel), its render frozen
  (:attr:`biolab.render.RetinaRenderer.frozen`);
* ``traced``: the same bridge with ``mi.render`` traced afresh every frame (``frozen = False``).

For ``bridge`` the frame is also split into its pose sync (kernel + BVH rebuild) and render.
Reported: median and fastest ms per frame, median CPU ms per frame of the process (all Dr.Jit
threads; less inflated than wall time by other processes on a shared machine), and the ratio
naive / bridge of the medians, the ONV's lighting noise at this spp with and without BSDF
samples (against a 1024-spp render), and kernels compiled in the timed frames (0 expected but for
the naive rebuild). The bar: ``bridge`` median ≤ 10 ms per frame on 2 cores.

Run: ``.venv/bin/python benchmarks/bench_bridge.py [--quick] [--json PATH]``.
"""

from __future__ import annotations

import statistics
import sys
import time

import common

BAR_MS = 10.0


class Naive:
    """A new scene of full-resolution meshes every frame, rendered by the bridge's own sensor."""

    def __init__(self, body, bridge, spp):
        from biolab.bridge import geom_meshes

        self.body, self.bridge, self.spp = body, bridge, spp
        self.meshes = geom_meshes(body.model, bridge.geoms, mesh_triangles=None,
                                  chord_error=bridge.config["chord_error"])
        from biolab.render import RetinaRenderer

        # Its own renderer (the same sensor settings): each frame gets a new scene.
        self.renderer = RetinaRenderer(bridge.scene, body.eyes(), spp=spp)

    def frame(self, eyes, seed):
        import mitsuba as mi
        import numpy as np

        gm, data = self.meshes, self.body.data
        world = gm.world_vertices(data.geom_xpos, data.geom_xmat).astype(np.float32)
        scene = {"type": "scene", **self.bridge.lights}
        face_slot = gm.face_slot()
        for k, color in enumerate(self.bridge.geom_colors):
            faces = gm.faces[face_slot == k]
            first = faces.min()
            verts = world[first:faces.max() + 1]
            props = mi.Properties()
            props["bsdf"] = mi.load_dict({"type": "diffuse", "reflectance": {"type": "rgb", "value": list(color)}})
            mesh = mi.Mesh(f"g{k}", len(verts), len(faces), props)
            params = mi.traverse(mesh)
            params["vertex_positions"] = mi.Float(verts.ravel())
            params["faces"] = mi.UInt32((faces - first).ravel())
            params.update()
            scene[f"g{k}"] = mesh
        self.renderer.scene = mi.load_dict(scene)
        try:
            return self.renderer.render(eyes, seed=seed)
        finally:
            # Release the frame's shapes and BSDFs at once: Dr.Jit's method calls in the render
            # kernel dispatch over every live instance, so stale ones would slow (and
            # recompile) the other variants' kernels in this process.
            self.renderer.scene = self.bridge.scene
            del scene


def lighting_noise(body, spp: int, seeds: int, reference_spp: int) -> dict:
    """ONV noise at ``spp`` against a ``reference_spp`` render, with and without BSDF samples.

    Returns, per ``bsdf_samples`` setting, the mean absolute error of surface photoreceptors
    relative to their mean (sky ones are exact) and the fraction of lit photoreceptors that
    read 0 (every light sample shadowed or below the horizon).
    """
    import numpy as np

    from biolab.bridge import BodyScene

    out = {}
    for bsdf_samples in (0, 1):
        scene = BodyScene(body.model, body.data, body.geom_parts, bsdf_samples=bsdf_samples)
        ref = scene.render(body.eyes(), spp=reference_spp).onv.reshape(2, 3, -1)
        surface = ~np.isclose(ref, scene.config["sky"], rtol=1e-4).all(axis=1)
        err, unlit = [], []
        for seed in range(seeds):
            onv = scene.render(body.eyes(), spp=spp, seed=seed).onv.reshape(2, 3, -1)
            err.append(np.abs(onv - ref).sum(axis=1)[surface].mean() / ref.sum(axis=1)[surface].mean())
            unlit.append(((onv.sum(axis=1) == 0) & (ref.sum(axis=1) > 0)).mean())
        out[f"bsdf_samples={bsdf_samples}"] = {"relative_error": round(float(np.mean(err)), 3),
                                              "unlit_fraction": round(float(np.mean(unlit)), 4)}
        del scene
    return out


def run(spp: int = 1, frames: int = 20, rounds: int = 5, quick: bool = False) -> dict:
    import drjit as dr
    import mujoco
    import numpy as np

    from biolab.backend import use_variant
    from biolab.body import build_body
    from biolab.bridge import BodyScene

    variant = use_variant("rgb")
    if quick:
        frames, rounds = 3, 1
    body = build_body()
    model, data = body.model, body.data
    qpos0 = data.qpos.copy()
    counter = [0]

    hinges = np.isin(model.jnt_type, [int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)])
    adr = model.jnt_qposadr[hinges]
    phase = 0.7 * np.arange(len(adr))

    def move():
        # A smooth wave over every hinge and slide joint (free joints keep their pose).
        counter[0] += 1
        data.qpos[:] = qpos0
        data.qpos[adr] += 0.05 * np.sin(0.15 * counter[0] + phase)
        mujoco.mj_forward(model, data)

    bridges = {"bridge": BodyScene(model, data, body.geom_parts),
               "top_level": BodyScene(model, data, body.geom_parts, nested_bvh=False),
               "full_mesh": BodyScene(model, data, body.geom_parts, mesh_triangles=None),
               "traced": BodyScene(model, data, body.geom_parts)}
    bridges["traced"].renderer(body.eyes(), spp).frozen = False
    naive = Naive(body, bridges["bridge"], spp)
    work = {name: (lambda b=b: b.render(body.eyes(), spp=spp, seed=1)) for name, b in bridges.items()}
    work["naive"] = lambda: naive.frame(body.eyes(), 1)
    out = {"benchmark": "bridge", "variant": variant, "spp": spp, "quick": quick,
           **common.drjit_host(), "bar_ms": BAR_MS,
           "photoreceptors_per_eye": body.eyes()[0].retina.n,
           "triangles": {n: int(b.meshes.n_faces) for n, b in bridges.items()},
           "geoms": int(len(bridges["bridge"].geoms))}
    for fn in work.values():  # first call: kernels compile, renderers are made
        move()
        fn()
    wall = {n: [] for n in work}
    cpu = {n: [] for n in work}
    compiles = {n: 0 for n in work}
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    sync_ms, render_ms, sync_cpu, render_cpu = [], [], [], []
    for order in common.alternating(work, rounds):
        for name in order:
            for _ in range(max(1, frames // 5) if name == "naive" else frames):
                move()
                dr.kernel_history()  # (returns and clears the history)
                c0, t0 = time.process_time(), time.perf_counter()
                work[name]()
                dr.sync_thread()
                wall[name].append(1e3 * (time.perf_counter() - t0))
                cpu[name].append(1e3 * (time.process_time() - c0))
                compiles[name] += sum(1 for k in dr.kernel_history() if not k.get("cache_hit", 1))
        # The shipped bridge's frame split into pose sync and render.
        b = bridges["bridge"]
        for _ in range(frames):
            move()
            eyes = body.eyes()
            c0, t0 = time.process_time(), time.perf_counter()
            if not b.sync():
                raise RuntimeError("the benchmark's motion left the body still")
            dr.sync_thread()
            c1, t1 = time.process_time(), time.perf_counter()
            b.renderer(eyes, spp).render(seed=1)
            dr.sync_thread()
            sync_ms.append(1e3 * (t1 - t0))
            render_ms.append(1e3 * (time.perf_counter() - t1))
            sync_cpu.append(1e3 * (c1 - c0))
            render_cpu.append(1e3 * (time.process_time() - c1))
    dr.set_flag(dr.JitFlag.KernelHistory, False)
    out["ms_per_frame"] = {n: {"median": round(statistics.median(v), 3), "min": round(min(v), 3),
                               "cpu_median": round(statistics.median(cpu[n]), 3), "frames": len(v),
                               "compiles": compiles[n]}
                           for n, v in wall.items()}
    out["bridge_sync_ms"] = round(statistics.median(sync_ms), 3)
    out["bridge_render_ms"] = round(statistics.median(render_ms), 3)
    out["bridge_split"] = {name: {"median": round(statistics.median(v), 3), "min": round(min(v), 3)}
                           for name, v in (("sync_ms", sync_ms), ("render_ms", render_ms),
                                           ("sync_cpu_ms", sync_cpu), ("render_cpu_ms", render_cpu))}
    med = {n: v["median"] for n, v in out["ms_per_frame"].items()}
    out["naive_over_bridge"] = round(med["naive"] / med["bridge"], 1)
    out["traced_over_bridge"] = round(med["traced"] / med["bridge"], 3)
    del bridges, naive, work
    out["lighting_noise"] = lighting_noise(body, spp, seeds=2 if quick else 16, reference_spp=64 if quick else 1024)
    out["pass"] = bool(med["bridge"] <= BAR_MS)
    out["load_avg"] = common.load_avg()
    return out


def table(res: dict) -> str:
    """Markdown rows of one result."""
    lines = ["| variant | triangles | ms/frame, median | fastest | CPU ms/frame | naive / variant | kernels compiled |",
             "|---|---|---|---|---|---|---|"]
    naive = res["ms_per_frame"]["naive"]["median"]
    for name in ("naive", "full_mesh", "top_level", "traced", "bridge"):
        r = res["ms_per_frame"][name]
        tri = res["triangles"].get(name, res["triangles"]["full_mesh"])
        lines.append(f"| {name} | {tri:,} | {r['median']:.2f} | {r['min']:.2f} | {r['cpu_median']:.2f} | "
                     f"{naive / r['median']:.1f} | {r['compiles']} |")
    return "\n".join(lines)


def summary_rows(res: dict) -> list[str]:
    """Rows of ``run.py``'s summary table (benchmark | measured | bar | result)."""
    b = res["ms_per_frame"]["bridge"]
    return [f"| body bridge: pose sync + both retinas, whole body, spp={res['spp']}, ms/frame | "
            f"{b['median']:.2f} (fastest {b['min']:.2f}; naive rebuild {res['ms_per_frame']['naive']['median']:.0f}, "
            f"x{res['naive_over_bridge']:.0f}) | <= {res['bar_ms']:.0f} | {common.verdict(res['pass'])} |"]


def heading(res: dict) -> str:
    """Heading of this benchmark's section in ``run.py``'s report (its table is :func:`table`)."""
    return f"Body bridge (whole body, {res['geoms']} geoms, spp={res['spp']}, interleaved rounds)"


def _options(ap) -> None:
    ap.add_argument("--spp", type=int, default=1)
    ap.add_argument("--frames", type=int, default=20, help="frames per variant and round")
    ap.add_argument("--rounds", type=int, default=5)


def _footer(res: dict) -> str:
    """The bridge's frame split and the lighting noise, printed after the table."""
    sp = res["bridge_split"]
    lines = [f"bridge: sync {sp['sync_ms']['median']:.2f} ms + render {sp['render_ms']['median']:.2f} ms (medians; "
             f"fastest {sp['sync_ms']['min']:.2f} + {sp['render_ms']['min']:.2f}); CPU: sync "
             f"{sp['sync_cpu_ms']['median']:.2f} (fastest {sp['sync_cpu_ms']['min']:.2f}) + render "
             f"{sp['render_cpu_ms']['median']:.2f} (fastest {sp['render_cpu_ms']['min']:.2f}) ms; "
             f"bar <= {res['bar_ms']} ms: {common.verdict(res['pass'])}",
             f"traced / frozen render (the same bridge, mi.render traced every frame): "
             f"{res['traced_over_bridge']:.3f}"]
    for setting, noise in res["lighting_noise"].items():
        lines.append(f"ONV noise at spp={res['spp']}, {setting}: mean relative error {noise['relative_error']:.3f}, "
                     f"unlit photoreceptors {noise['unlit_fraction']:.1%}")
    return "\n".join(lines)


def main(argv=None) -> int:
    return common.main(
        argv, __doc__, lambda a: run(spp=a.spp, frames=a.frames, rounds=a.rounds, quick=a.quick), table,
        quick_help="a few-second smoke run", options=_options, footer=_footer,
        headline=lambda res: (f"whole body: {res['geoms']} geoms, {res['photoreceptors_per_eye']} photoreceptors "
                              f"per eye, spp={res['spp']}, {res['variant']}, {res['threads']} threads, "
                              f"load {res['load_avg']}"))


if __name__ == "__main__":
    sys.exit(main())
