"""``biolab synth foveation``: the foveation training set, chunk by chunk, resumable.

Chunk ``k`` holds pairs ``[k·chunk, (k+1)·chunk)``. Its targets, gazes and render seeds come
from ``numpy.random.default_rng([seed, k])`` alone, so a chunk is the same whether it is made
first, after a resume, or by another Ray worker: resumed and distributed runs equal an
uninterrupted one bit for bit (Dr.Jit's independent sampler depends only on the seed and the
sample index).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from ..errors import BiolabError, check_range
from . import store
from .synthesis import DEFAULT_BATCH, DEFAULT_LAYOUT, DEFAULT_SCENE, DEFAULT_SPP, PairRenderer
from .targets import TargetRanges, sample_targets

DEFAULT_CHUNK = 256          # pairs per chunk: 11 MB of float16 ONVs before compression


@dataclass(frozen=True)
class SynthConfig:
    """Everything a foveation dataset's content depends on (stored in its attrs).

    Attributes
    ----------
    seed:
        Data seed: targets, gazes and render seeds of chunk k come from ``(seed, k)``.
    spp, batch:
        Samples per photoreceptor; views per render call (the kernel's batch).
    chunk:
        Pairs per chunk (a multiple of ``batch // 2``).
    layout, layout_params, retina_seed:
        Both eyes' retina.
    scene, variant:
        The scene (a sphere with id ``target``, or ``"body"``: the cannon's ball seen from the
        seated body, :mod:`biolab.data.body_scene`) and the Mitsuba variant (mode).
    ranges:
        The randomisation (:class:`~biolab.data.targets.TargetRanges`); default the scene's
        (``TargetRanges()``, or :data:`~biolab.data.body_scene.BODY_RANGES` for the body).
    """

    seed: int = 0
    spp: int = DEFAULT_SPP
    batch: int = DEFAULT_BATCH
    chunk: int = DEFAULT_CHUNK
    layout: str = DEFAULT_LAYOUT
    layout_params: dict = field(default_factory=dict)
    retina_seed: int = 0
    scene: str = DEFAULT_SCENE
    variant: str = "rgb"
    ranges: TargetRanges | None = None

    def __post_init__(self):
        if self.ranges is None:
            from .body_scene import BODY_RANGES, BODY_SCENE

            object.__setattr__(self, "ranges", BODY_RANGES if self.scene == BODY_SCENE else TargetRanges())
        check_range("synth", "seed", self.seed, 0, 2**63 - 1, integer=True)
        check_range("synth", "chunk", self.chunk, 1, 1 << 20, integer=True)
        check_range("synth", "batch", self.batch, 2, 1 << 16, integer=True)
        if self.batch % 2 or self.chunk % (self.batch // 2):
            raise BiolabError(f"synth: chunk={self.chunk} pairs must be a multiple of batch/2={self.batch // 2} "
                              f"(batch={self.batch} views is even: two eyes per pair)")

    def renderer(self):
        """The scene's pair renderer: :class:`PairRenderer`, or a
        :class:`~biolab.data.body_scene.BodyPairRenderer` for ``scene="body"``."""
        from .body_scene import BODY_SCENE, BodyPairRenderer

        if self.scene == BODY_SCENE:
            return BodyPairRenderer(batch=self.batch, spp=self.spp, layout=self.layout,
                                    layout_params=self.layout_params, retina_seed=self.retina_seed,
                                    variant=self.variant)
        return PairRenderer(batch=self.batch, spp=self.spp, layout=self.layout, layout_params=self.layout_params,
                            retina_seed=self.retina_seed, scene=self.scene, variant=self.variant)

    def attrs(self, features: int) -> dict:
        """The dataset attrs (CONTRACTS.md) for ``features`` values per ONV."""
        from ..backend import use_variant

        scene, digest = store.scene_digest(self.scene)
        return {"format": store.FORMAT, "chunk": self.chunk, "features": features, "eyes": ["left", "right"],
                "layout": self.layout, "layout_params": dict(self.layout_params),
                "seeds": {"data": self.seed, "retina": self.retina_seed}, "scene": scene,
                "scene_sha256": digest, "variant": use_variant(self.variant), "spp": self.spp,
                "batch": self.batch, "label_definition": store.LABEL_DEFINITION, "label_units": "deg",
                "ranges": self.ranges.to_dict(), "code_version": store.code_version(),
                "eye_positions_m": {"left": [0.0315, 0.0, 0.0], "right": [-0.0315, 0.0, 0.0]},
                "onv_dtype": "float16"}

    def to_dict(self) -> dict:
        d = asdict(self)
        d["ranges"] = self.ranges.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "SynthConfig":
        return cls(**{**d, "ranges": TargetRanges.from_dict(d["ranges"])})


def chunk_maker(cfg_dict: dict):
    """``make(k, rows)`` of a Ray actor: one renderer, on one Dr.Jit thread
    (:mod:`biolab.data.distributed`)."""
    import drjit as dr

    dr.set_thread_count(1)
    cfg = SynthConfig.from_dict(cfg_dict)
    renderer = cfg.renderer()
    return lambda k, rows: make_chunk(cfg, renderer, k, rows)


def make_chunk(cfg: SynthConfig, renderer: PairRenderer, k: int, rows: int | None = None) -> dict:
    """Chunk ``k``'s arrays (its first ``rows`` pairs; all ``cfg.chunk`` by default).

    The whole chunk's randomness is drawn whatever ``rows`` is, so a short last chunk holds
    the first rows of the full one.
    """
    rng = np.random.default_rng([cfg.seed, k])
    shared = renderer.pairs_per_call if getattr(renderer, "shared_target", False) else 1
    s = sample_targets(rng, cfg.chunk, cfg.ranges, share=shared)
    seeds = rng.integers(0, 2**32, size=cfg.chunk // renderer.pairs_per_call)
    colors = rng.integers(0, len(cfg.ranges.colors), size=len(seeds))
    m = cfg.chunk if rows is None else rows
    per = renderer.pairs_per_call
    onv = np.empty((m, 2, renderer.features), dtype=np.float16)
    for c in range(-(-m // per)):
        sl = slice(c * per, min(m, (c + 1) * per))
        renderer.render(s["target"][sl], s["radius"][sl], s["gaze"][sl], seeds[c:c + 1],
                        color=cfg.ranges.colors[colors[c]], out=onv[sl])
    return {"onv": onv, **{name: s[name][:m].astype(np.float32) for name in store.ARRAYS if name != "onv"}}


def synthesize(out, n: int, cfg: SynthConfig = SynthConfig(), ray_address: str | None = None,
               workers: int | None = None, progress: bool = True, renderer: PairRenderer | None = None) -> Path:
    """Make (or resume, or extend) the foveation dataset of ``n`` pairs at ``out``.

    Parameters
    ----------
    out:
        The dataset folder (new, empty, or an earlier run's with the same ``cfg``).
    n:
        Pairs wanted in total.
    cfg:
        The synthesis configuration.
    ray_address:
        None: render in this process. ``"local"``: start Ray on this machine's cores.
        Otherwise the address of a running Ray cluster (``ray.init(address=…)``).
    workers:
        Ray render workers (default: the cluster's CPUs).
    progress:
        Show a tqdm bar (pairs, rate, ETA).
    renderer:
        A ``cfg.renderer()`` to reuse (its kernel stays compiled across calls).

    Returns
    -------
    Path
        ``out``; ``zarr.open_group(out).attrs["n"] >= n`` on return.
    """
    from tqdm.auto import tqdm

    n = check_range("synth", "n", n, 1, 10**10, integer=True)
    if ray_address is None:
        renderer = renderer or cfg.renderer()
        features = renderer.features
    else:
        from .distributed import check_workers, features_of

        check_workers(workers)
        features = features_of(cfg)
    group, done = store.create_or_resume(out, n, cfg.attrs(features))
    if done >= n:
        return Path(out)
    first = done // cfg.chunk        # a partial last chunk of an earlier, smaller run is redone
    bar = tqdm(total=n, initial=first * cfg.chunk, unit="pair", desc="synth foveation", disable=not progress,
               smoothing=0.1)
    writer = store.ChunkWriter(group, on_done=lambda k, m: bar.update(m))
    try:
        if ray_address is None:
            for k in range(first, -(-n // cfg.chunk)):
                rows = min(cfg.chunk, n - k * cfg.chunk)
                writer.put(k, make_chunk(cfg, renderer, k, rows), k * cfg.chunk + rows)
        else:
            from .distributed import write_chunks

            write_chunks(writer, partial(chunk_maker, cfg.to_dict()), first, n, cfg.chunk, ray_address, workers)
    finally:
        # On an interrupt the chunk in flight still completes (and is committed) before exiting.
        writer.close()
        bar.close()
    return Path(out)
