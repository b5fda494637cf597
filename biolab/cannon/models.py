"""The cannon's default networks: synthesized and trained on first use, cached, reused.

The main job (``make demo``) needs foveation networks that see the body scene. None ship with
the lab (nothing downloads at run time), so :func:`default_models` makes them at a reduced
scale, :data:`RECIPE`: a body-scene foveation dataset (``biolab synth foveation --scene body``)
and the paper's network trained on it for each eye. The measured cost on the 2-core machine is
in the README ("The cannon").

The cache lives in ``$BIOLAB_CACHE`` (default ``~/.cache/biolab``) under ``cannon-<key>``,
where ``key`` is the digest of the recipe together with the body scene's digest: a changed
recipe, body or bridge makes (and caches) new networks, and the old ones are left alone.
Synthesis and training are both resumable, so an interrupted first run continues where it was
stopped.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

#: The reduced-scale recipe of the default networks: 100,000 body-scene pairs (the paper used
#: 1M sphere pairs), the paper's network, 2 epochs per eye (in a 4-epoch run on the same data
#: the validation MSE was best at epoch 2 for the left eye and epoch 1 for the right: README).
RECIPE = {
    "synth": {"n": 100000, "seed": 0, "spp": 1, "batch": 32, "chunk": 256, "scene": "body"},
    "train": {"epochs": 2, "batch": 256, "lr": 3e-4, "lr_decay": 1e-4, "seed": 0, "patience": 10},
}
#: A tiny recipe of the same code path (a 288-photoreceptor retina, a 16-8 network): for tests
#: and notebooks on a fresh machine, seconds to make; its networks do not foveate.
TINY = {
    "synth": {"n": 64, "seed": 0, "spp": 1, "batch": 8, "chunk": 32, "scene": "body",
              "layout_params": {"rings": 12, "angles": 24}},
    "train": {"epochs": 1, "batch": 16, "lr": 1e-3, "lr_decay": 0.0, "seed": 0, "patience": 10,
              "net": {"hidden": [16, 8]}},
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
    from ..errors import BiolabError
    from ..train import fit

    if isinstance(recipe, str):
        if recipe not in SCALES:
            raise BiolabError(f"cannon: unknown scale {recipe!r}; known: {', '.join(SCALES)}")
        recipe = SCALES[recipe]
    home = Path(root or cache_dir()) / f"cannon-{recipe_key(recipe)}"
    paths = tuple(home / eye / "model.pt" for eye in ("left", "right"))
    done = home / "done.json"
    if done.is_file() and all(p.is_file() for p in paths):
        return paths
    home.mkdir(parents=True, exist_ok=True)
    (home / "recipe.json").write_text(json.dumps(recipe, indent=1))
    synth = dict(recipe["synth"])
    n = synth.pop("n")
    data = synthesize(home / "data", n, SynthConfig(**synth), progress=progress)
    paths = tuple(Path(fit(data, home / eye, eye=eye, progress=progress, **recipe["train"]))
                  for eye in ("left", "right"))
    done.write_text(json.dumps({"recipe": recipe, "models": [str(p) for p in paths]}, indent=1))
    return paths
