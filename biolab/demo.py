"""The main job on its embedded defaults: render every bundled scene and draw both retinas.

Until the cannon demo exists this is what ``make demo`` runs: the paper's Fig. 4 (both
retinas' photoreceptors) and, for each scene in ``scenes/``, both eyes' ONVs (npz, the CLI's
contract) and their retinal response maps (Figs. 6-7).
"""

from __future__ import annotations

from pathlib import Path

from tqdm import tqdm

from .eye import Binocular
from .render import RetinaRenderer
from .resources import scenes_dir
from .viz import plot_layouts, save_png


def run_demo(output="out", spp: int = 16, seed: int = 0) -> list[Path]:
    """Render the bundled scenes with two paper-default eyes; return the files written."""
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
    print("wrote " + ", ".join(str(p) for p in written))
    return written
