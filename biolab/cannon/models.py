"""The cannon's default networks: foveation networks made on first use, cached, reused; motor
networks shipped with the lab.

The main job (``make demo``) needs foveation networks that see the body scene. None ship with
the lab (nothing downloads at run time), so :func:`default_models` makes them at a reduced
scale, :data:`RECIPE`: a body-scene foveation dataset (``biolab synth foveation --scene body``)
and the paper's network trained on it for each eye. The measured cost on the 2-core machine is
in the docs/cannon.md.

The cache lives in ``$BIOLAB_CACHE`` (default ``~/.cache/biolab``) under ``cannon-<key>``,
where ``key`` is the digest of the recipe together with the body scene's digest: a changed
recipe, body or bridge makes (and caches) new networks, and the old ones are left alone.
Synthesis and training are both resumable, so an interrupted first run continues where it was
stopped.

The motor networks, a voluntary and a reflex DNN per complex, ship in ``models/motor/``
(:func:`shipped_motor_models`; provenance and recipe in ``models/README.md``): they depend on the
body alone, not on the retinas or the scene, and their data (teacher reaches and head turns with
the static optimisation) took hours on this lab's 2 cores, beyond the first run's 20 minutes.
Each file records its complex's muscle names; a body whose muscles differ refuses them
(:func:`biolab.control.policy.check_motor_model`).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

#: The reduced-scale recipe of the default networks: 100,000 body-scene pairs (the paper used
#: 1M sphere pairs), the paper's hidden layers behind the red-ON front (:mod:`biolab.nets.fronts`:
#: 3,600 inputs), labels compressed with a 2° knee (:mod:`biolab.nets.scaled`), 8 epochs per eye.
#: On the raw ONV with plain MSE the same network and data learnt almost nothing beyond the
#: fovea (docs/cannon.md).
RECIPE = {
    "synth": {"n": 100000, "seed": 0, "spp": 1, "batch": 32, "chunk": 256, "scene": "body"},
    "train": {"epochs": 8, "batch": 256, "lr": 3e-4, "lr_decay": 1e-4, "seed": 0, "patience": 10,
              "front": "red_on", "label_knee": 2.0},
}
#: A tiny recipe of the same code path (a 288-photoreceptor retina, a 16-8 network): for tests
#: and notebooks on a fresh machine, seconds to make; its networks do not foveate.
TINY = {
    "synth": {"n": 64, "seed": 0, "spp": 1, "batch": 8, "chunk": 32, "scene": "body",
              "layout_params": {"rings": 12, "angles": 24}},
    "train": {"epochs": 1, "batch": 16, "lr": 1e-3, "lr_decay": 0.0, "seed": 0, "patience": 10,
              "net": {"hidden": [16, 8]}, "front": "red_on", "label_knee": 2.0},
}
#: Recipes by name (``biolab demo --scale``, ``biolab run cannon --scale``).
SCALES = {"default": RECIPE, "tiny": TINY}


def cache_dir() -> Path:
    """``$BIOLAB_CACHE`` or ``~/.cache/biolab``."""
    return Path(os.environ.get("BIOLAB_CACHE") or Path.home() / ".cache" / "biolab")


def recipe_key(recipe: dict = RECIPE) -> str:
    """The cache key: digest of the recipe and of the body scene it renders."""
    from ..data.store import scene_digest

    text = json.dumps([recipe, scene_digest("body")[1]], sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def default_models(recipe: dict | str = RECIPE, root=None, progress: bool = True) -> tuple[Path, Path]:
    """Paths of the (left, right) cannon foveation models, made first if not cached.

    Parameters
    ----------
    recipe:
        ``{"synth": …, "train": …}`` (default :data:`RECIPE`): the dataset (``n`` and
        :class:`biolab.data.SynthConfig` fields) and :func:`biolab.train.fit` keywords; or the
        name of one of :data:`SCALES`.
    root:
        Cache folder (default :func:`cache_dir`).
    progress:
        Progress bars.
    """
    from ..data import SynthConfig, synthesize
    from ..train import fit

    recipe = _recipe(recipe)
    cached = cached_default_models(recipe, root)
    if cached is not None:
        return cached
    home = Path(root or cache_dir()) / f"cannon-{recipe_key(recipe)}"
    done = home / "done.json"
    home.mkdir(parents=True, exist_ok=True)
    (home / "recipe.json").write_text(json.dumps(recipe, indent=1))
    synth = dict(recipe["synth"])
    n = synth.pop("n")
    data = synthesize(home / "data", n, SynthConfig(**synth), progress=progress)
    paths = tuple(Path(fit(data, home / eye, eye=eye, progress=progress, **recipe["train"]))
                  for eye in ("left", "right"))
    done.write_text(json.dumps({"recipe": recipe, "models": [str(p) for p in paths]}, indent=1))
    return paths


def cached_default_models(recipe: dict | str = RECIPE, root=None) -> tuple[Path, Path] | None:
    """Paths of the (left, right) cannon foveation models of ``recipe`` if they are cached, else
    None (nothing is made; :func:`default_models`'s parameters)."""
    recipe = _recipe(recipe)
    home = Path(root or cache_dir()) / f"cannon-{recipe_key(recipe)}"
    paths = tuple(home / eye / "model.pt" for eye in ("left", "right"))
    return paths if (home / "done.json").is_file() and all(p.is_file() for p in paths) else None


def _recipe(recipe: dict | str) -> dict:
    from ..errors import BiolabError

    if isinstance(recipe, str):
        if recipe not in SCALES:
            raise BiolabError(f"cannon: unknown scale {recipe!r}; known: {', '.join(SCALES)}")
        recipe = SCALES[recipe]
    return recipe


#: The complexes whose motor networks ship with the lab, in the order the loop is given them.
MOTOR_COMPLEXES = ("neck", "left_arm", "right_arm", "left_leg", "right_leg")


def shipped_motor_models(root=None) -> dict[str, tuple[Path, Path]]:
    """The motor networks that ship with the lab: ``{complex: (voluntary, reflex)}`` model files.

    Parameters
    ----------
    root:
        The folder of ``<complex>/voluntary.pt`` and ``<complex>/reflex.pt`` (default
        ``models/motor`` of :func:`biolab.resources.models_dir`).
    """
    from ..errors import BiolabError
    from ..resources import models_dir

    root = Path(root) if root is not None else models_dir() / "motor"
    paths = {c: (root / c / "voluntary.pt", root / c / "reflex.pt") for c in MOTOR_COMPLEXES}
    missing = [str(p) for pair in paths.values() for p in pair if not p.is_file()]
    if missing:
        raise BiolabError(f"the shipped motor networks are missing ({', '.join(missing)}): restore models/ from the "
                          "repository, or run with --motor teachers")
    return paths


#: Initial-eccentricity bins (deg) of :func:`eccentricity_errors`.
ECC_BINS = ((0, 1), (1, 2), (2, 5), (5, 10), (10, 20), (20, 40), (40, 60))


def eccentricity_errors(model, dataset_dir, eye: str = "left", bins=ECC_BINS) -> list[dict]:
    """A foveation model's label error on its dataset's validation split, by initial eccentricity.

    Open loop, one saccade: the error is ``|(Δθ, Δφ) − label|`` (deg) of each validation pair
    whose retina sees anything, against the ball's eccentricity ψ before the saccade. The split
    is the one :func:`biolab.train.fit` held out (its seed and fraction, from ``model.meta``).

    Parameters
    ----------
    model:
        A loaded foveation model (:func:`biolab.train.load_model`).
    dataset_dir:
        The foveation dataset it was trained on (its ``eccentricity`` array is read).
    eye:
        The model's eye.
    bins:
        (lo, hi) eccentricity ranges, deg.

    Returns
    -------
    list of dict
        Per bin: ``lo``, ``hi``, ``pairs``, ``median`` and ``p90`` error (deg).
    """
    import numpy as np
    import torch
    import zarr

    from ..train.dataset import FoveationData

    cfg = model.meta["config"]
    data = FoveationData(dataset_dir, eye)
    ecc_all = zarr.open_group(str(dataset_dir), mode="r")["eccentricity"]
    err, ecc = [], []
    for i, rows in enumerate(data.split(cfg["seed"], cfg["val_fraction"]).val):
        if rows.size:
            x, y = data.read_chunk(i, rows)
            start, stop = data.bounds(i)
            keep = data.informative(x)
            with torch.no_grad():
                pred = model(torch.from_numpy(x[keep])).numpy()
            err.append(np.linalg.norm(pred - y[keep], axis=1))
            ecc.append(np.asarray(ecc_all[start:stop, data.eye_index])[rows][keep])
    err, ecc = np.concatenate(err), np.concatenate(ecc)
    table = []
    for lo, hi in bins:
        e = err[(ecc >= lo) & (ecc < hi)]
        table.append(dict(lo=lo, hi=hi, pairs=int(e.size), median=float(np.median(e)) if e.size else float("nan"),
                          p90=float(np.percentile(e, 90)) if e.size else float("nan")))
    return table
