"""Regenerate the image references of the bundled scenes (``tests/references/``).

The one command::

    make references            # runs: .venv/bin/python tests/make_references.py

For every scene in :func:`biolab.resources.scenes_dir` it renders, in ``llvm_ad_rgb``, the ONVs
of the views of :func:`views` (``Binocular()`` at its default pose and, where the scene has a
``target`` shape, both eyes foveating it) in ``REF_PASSES`` independent passes of ``REF_SPP``
samples per photoreceptor (seeds ``REF_SEED + k``), and writes

``tests/references/<scene>.npz``
    ``mean`` (B, 3N) float32 mean ONV over the passes; ``var_mean`` (B, 3N) float32 variance of
    that mean (the unbiased per-pass variance divided by the number of passes); ``to_world``
    (B, 4, 4) the views' poses; ``retina_xy`` (B, N, 2) float32 their photoreceptors (mm); and
    ``meta``, a JSON string: biolab/mitsuba/drjit versions, variant, spp, passes, seeds, layout,
    views (name, side, θ, φ), raster size.
``tests/references/<scene>.png``
    the response maps (:func:`biolab.viz.response_image`, default tone map) of the *stored*
    float32 mean ONVs, 8-bit sRGB (``round(255 · value)``): a grid of ``RASTER_SIZE``² tiles,
    ``RASTER_GAP`` grey pixels apart, one column per view in the order of ``meta["views"]``, one
    row per extent of ``RASTER_EXTENTS_MM`` (the whole retina, then the central 2 mm).

``tests/test_references.py`` compares fresh renders against these files with a per-receptor
Z-test (Mitsuba's methodology) and checks the PNG against the response map of ``mean``. Rerun
this script after an *intended* change of what the scenes, the eyes, the renderer or the response
map produce, look at the PNGs, and commit the files.

Options: ``--scenes foveation ...`` (default: all), ``--out DIR`` (default: tests/references).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

VARIANT = "llvm_ad_rgb"
#: The reference: REF_PASSES independent passes of REF_SPP samples per photoreceptor.
REF_SPP = 256
REF_PASSES = 64
REF_SEED = 1_000_000
#: What tests/test_references.py renders (fewer passes, fewer samples, other seeds).
TEST_SPP = 256
TEST_PASSES = 8
TEST_SEED = 2_000_000
#: Response-map tiles in the PNG.
RASTER_SIZE = 192
#: Rows of tiles: the whole retina (extent None: the full mosaic) and the central 2 mm (the fovea,
#: where half the photoreceptors of the paper's log-polar layout are).
RASTER_EXTENTS_MM = (None, 2.0)
RASTER_GAP = 4
RASTER_GAP_VALUE = 96

REFERENCES_DIR = Path(__file__).resolve().parent / "references"
COMMAND = "make references  (= .venv/bin/python tests/make_references.py)"


def scene_names() -> list[str]:
    """The bundled scenes, by name."""
    from biolab.resources import scenes_dir

    return sorted(p.stem for p in scenes_dir().glob("*.xml"))


def views(scene) -> tuple[list[str], list]:
    """The reference views of a loaded scene: (names, eyes).

    ``Binocular()`` at its default pose (gaze straight ahead) and, if the scene has a shape
    ``target``, the same two eyes turned to foveate its centre (``Eye.looking_at``).
    """
    import biolab
    from biolab.render import SceneObjects

    left, right = biolab.Binocular()
    names, eyes = ["left", "right"], [left, right]
    objects = SceneObjects(scene)
    if "target" in objects.ids():
        target = objects.position("target")
        names += ["left_gaze", "right_gaze"]
        eyes += [left.looking_at(target), right.looking_at(target)]
    return names, eyes


def render_passes(scene, eyes, spp: int, seeds) -> np.ndarray:
    """(K, B, 3N) float32 ONVs of ``len(seeds)`` independent passes of ``spp`` samples."""
    import biolab

    renderer = biolab.RetinaRenderer(scene, eyes, spp=spp, variant=VARIANT)
    return np.stack([renderer.render(seed=int(s)).onv for s in seeds])


def pass_statistics(passes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean over passes and the variance of that mean (unbiased per-pass variance / K), float64."""
    p = np.asarray(passes, dtype=np.float64)
    k = len(p)
    if k < 2:
        raise ValueError("need at least two passes to estimate a variance")
    return p.mean(axis=0), p.var(axis=0, ddof=1) / k


def to_uint8(image: np.ndarray) -> np.ndarray:
    """[0, 1] floats to 8-bit values, ``round(255 · v)``."""
    return np.round(np.clip(image, 0.0, 1.0) * 255.0).astype(np.uint8)


def rasters(onvs: np.ndarray, layouts, size: int = RASTER_SIZE,
            extents_mm=RASTER_EXTENTS_MM) -> np.ndarray:
    """(R, B, size, size, 3) uint8 response maps of the float32 ONVs ``onvs`` (B, 3N).

    Row r draws every view with ``extent_mm=extents_mm[r]`` (``None``: the whole mosaic).
    """
    from biolab.viz import response_image

    return np.stack([np.stack([to_uint8(response_image(np.asarray(o, np.float32), lay, size,
                                                       extent_mm=extent))
                               for o, lay in zip(onvs, layouts)]) for extent in extents_mm])


def tile(images: np.ndarray, gap: int = RASTER_GAP, gap_value: int = RASTER_GAP_VALUE) -> np.ndarray:
    """A grid picture of (R, B, S, S, 3) tiles, ``gap`` grey pixels apart."""
    rows, cols, s = images.shape[:3]
    grid = np.full((rows * s + (rows - 1) * gap, cols * s + (cols - 1) * gap, 3), gap_value, np.uint8)
    for r in range(rows):
        for c in range(cols):
            grid[r * (s + gap): r * (s + gap) + s, c * (s + gap): c * (s + gap) + s] = images[r, c]
    return grid


def untile(grid: np.ndarray, rows: int, cols: int, size: int, gap: int = RASTER_GAP) -> np.ndarray:
    """Inverse of :func:`tile`: (rows, cols, size, size, 3)."""
    step = size + gap
    return np.stack([np.stack([grid[r * step: r * step + size, c * step: c * step + size, :3]
                               for c in range(cols)]) for r in range(rows)])


def write_png(path: Path, strip: np.ndarray, text: dict[str, str]) -> None:
    from PIL import Image, PngImagePlugin

    info = PngImagePlugin.PngInfo()
    for k, v in text.items():
        info.add_text(k, v)
    Image.fromarray(strip, "RGB").save(path, optimize=True, pnginfo=info)


def read_png(path: Path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as im:
        return np.asarray(im.convert("RGB"), dtype=np.uint8)


def make(name: str, out: Path = REFERENCES_DIR) -> tuple[Path, Path]:
    """Render and write the reference of the bundled scene ``name``."""
    import drjit as dr
    import mitsuba as mi

    import biolab
    from biolab.render import load_scene

    biolab.use_variant(VARIANT)
    scene = load_scene(name)
    names, eyes = views(scene)
    seeds = [REF_SEED + k for k in range(REF_PASSES)]
    passes = render_passes(scene, eyes, REF_SPP, seeds)
    mean, var_mean = pass_statistics(passes)
    mean, var_mean = mean.astype(np.float32), var_mean.astype(np.float32)
    layouts = [e.retina for e in eyes]
    first = eyes[0]
    meta = {
        "biolab_version": biolab.__version__, "mitsuba_version": mi.__version__,
        "drjit_version": dr.__version__, "variant": VARIANT, "scene": name,
        "spp": REF_SPP, "passes": REF_PASSES, "seed": REF_SEED, "seeds": seeds,
        "layout": first.layout, "layout_params": first.layout_params, "layout_seed": first.seed,
        "n": layouts[0].n, "optics": first.optics, "optics_params": first.optics_params,
        "onv": "RGB channel-major [R1..RN, G1..GN, B1..BN] per view",
        "views": [{"name": nm, "side": e.side, "position": list(e.position), "theta": e.theta,
                   "phi": e.phi} for nm, e in zip(names, eyes)],
        "raster_size": RASTER_SIZE, "raster_gap": RASTER_GAP, "raster_extents_mm": list(RASTER_EXTENTS_MM),
        "raster": "tile (row r, column v) = round(255 * biolab.viz.response_image(mean[v], layout, "
                  "raster_size, extent_mm=raster_extents_mm[r])), default tone map",
        "command": COMMAND,
    }
    out.mkdir(parents=True, exist_ok=True)
    npz = out / f"{name}.npz"
    np.savez_compressed(npz, mean=mean, var_mean=var_mean,
                        to_world=np.stack([e.to_world() for e in eyes]),
                        retina_xy=np.stack([lay.xy for lay in layouts]).astype(np.float32),
                        meta=np.array(json.dumps(meta, sort_keys=True)))
    png = out / f"{name}.png"
    write_png(png, tile(rasters(mean, layouts)),
              {"Title": f"biolab reference response maps: {name}",
               "Description": "columns: " + ", ".join(names) + "; rows: extent_mm "
                              + ", ".join(map(str, RASTER_EXTENTS_MM)),
               "Software": f"biolab {biolab.__version__}, {COMMAND}"})
    return npz, png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenes", nargs="+", default=None, help="scene names (default: all bundled)")
    parser.add_argument("--out", type=Path, default=REFERENCES_DIR, help="output folder")
    args = parser.parse_args(argv)
    names = args.scenes or scene_names()
    start = time.perf_counter()
    for name in names:
        t0 = time.perf_counter()
        npz, png = make(name, args.out)
        print(f"{name}: {npz} ({npz.stat().st_size / 1024:.0f} KiB), {png} "
              f"({png.stat().st_size / 1024:.0f} KiB) in {time.perf_counter() - t0:.1f} s")
    print(f"{len(names)} references, {REF_PASSES} passes x {REF_SPP} spp, "
          f"{time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    sys.exit(main())
