"""The main job on its embedded defaults: the retinas, the scenes, the body, and the cannon.

What ``make demo`` runs: the paper's Fig. 4 (both retinas' photoreceptors); for each scene in
``scenes/``, both eyes' ONVs (npz, the CLI's contract) and their retinal response maps (Figs.
6-7); the musculoskeletal body with its left arm raised into view, muscles coloured by
activation, beside both retinas (Figs. 7-8); and the cannon demo (Fig. 8, :mod:`biolab.cannon`):
balls shot at the seated human, who sees them only through its retinas, foveates them with its
networks and intercepts them with its limbs, into ``out/cannon/`` (metrics, tables, a video).
The cannon's foveation networks are made on the first run (at the reduced scale of
:data:`biolab.cannon.models.RECIPE`) and cached (:func:`biolab.cannon.models.default_models`);
its motor networks ship with the lab (:func:`biolab.cannon.models.shipped_motor_models`).
"""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from .eye import Binocular
from .render import RetinaRenderer
from .resources import scenes_dir
from .viz import plot_layouts, save_png


#: The demo's pose (degrees): the left arm raised into both eyes' view, as in the paper's Fig. 7.
RAISED_LEFT_ARM = {"shoulder_elv_l": 100, "elv_angle_l": 70, "elbow_flexion_l": 90}


def run_demo(output="out", spp: int = 16, seed: int = 0, balls: int = 10, scale: str = "default",
             motor: str = "networks") -> list[Path]:
    """Render the bundled scenes with two paper-default eyes, the body, and run the cannon
    (``balls`` shots, foveation models of ``scale``, muscles driven by ``motor``: the shipped
    motor DNNs or the teachers, :func:`biolab.cannon.cli.cannon_run`); return the files written."""
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    left, right = Binocular(seed=seed)
    written = [save_png(plot_layouts(left.retina, right.retina), out / "retinas.png")]
    scenes = sorted(scenes_dir().glob("*.xml"))
    for path in tqdm(scenes, desc="scenes", unit="scene"):
        result = RetinaRenderer(path, [left, right], spp=spp).render(seed=seed)
        for view, eye in enumerate(result.eyes):
            written.append(result.save(out / f"{path.stem}_{eye}.npz", view=view))
        written.append(save_png(result.figure(), out / f"{path.stem}.png"))
        tqdm.write(f"{path.stem}: {result!r}")
    from .bridge.cli import body_figure

    figure, scene, _ = body_figure(RAISED_LEFT_ARM, {"left_arm": 0.8}, retina_spp=spp, seed=seed)
    written.append(save_png(figure, out / "body.png"))
    tqdm.write(f"body: {scene!r}")
    if balls:
        from .cannon.cli import cannon_run

        # an older lab's run (another configuration) in out/cannon is kept aside, not refused
        report = cannon_run(out / "cannon", balls, seed=seed, scale=scale, motor=motor, other_run="move")
        tqdm.write(f"cannon: {report!r}")
        written += [out / "cannon" / name for name in ("metrics.json", "shots.csv", "frames.csv", "cannon.gif")]
    print("wrote " + ", ".join(str(p) for p in written))
    return written
