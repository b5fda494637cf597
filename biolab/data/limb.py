"""``biolab synth limb``: the limb vision DNNs' training set, sample by sample from the live body scene.

One sample, as the paper makes them ("a red sphere is presented in the visual field and the
trained foveation DNNs are allowed to foveate the sphere. Then, a limb is extended toward the
sphere"):

1. the seated body (:func:`biolab.body.build_body`) and a reachable target: the end effector's
   position in a random posture of the complex (:func:`biolab.control.evaluate.draw_posture`, as
   the teacher's reaches draw targets), kept only if both eyes can turn onto it within their
   joint ranges less :data:`EYE_MARGIN_DEG` (the head does not turn yet, so the arm targets far
   to the side and the foot targets below the eyes' range, about two thirds of the draws of
   every limb, are drawn again);
2. the limb "articulated towards it": a second random posture (the start of a reach) and the
   complex's joints a share ``s`` (uniform in [0, 1]) of the way from it to the target's
   posture, couplings satisfied, so the discrepancy ranges from a whole reach to zero;
3. the target shown as a red sphere (:func:`biolab.reaching.show_target`) and both eyes turned
   onto it: ideally (:func:`biolab.reaching.episode.look_at`, the default) or by trained foveation
   DNNs, which saccade :data:`DEFAULTS` ``["saccades"]`` times from a gaze perturbed by up to
   ``perturb_deg`` (an eye without a model is turned ideally);
4. both retinas' ONVs rendered from the live scene by one :class:`biolab.bridge.BodyScene`
   (both eyes in one kernel call).

The label is ``(Δx, Δy, Δz)`` = end effector (``site_xpos`` of the complex's end-effector site)
minus the target, metres, MuJoCo world frame (z up).

Format ``biolab.limb/1`` (zarr group, first axis samples, chunked by ``attrs["chunk"]``)
--------------------------------------------------------------------------------------
``onv``             (n, 2, F) float16, eye axis 0 = left, 1 = right, F = 3 N channel-major
``label``           (n, 3) float32 end effector minus target (m, world)
``target``          (n, 3) float32 the sphere's centre (m, world)
``effector``        (n, 3) float32 the end effector (m, world)
``eyes``            (n, 2, 3) float32 both eyes' centres (m, world): the cyclopean eye is their mean
``gaze``            (n, 2, 2) float32 each eye's (θ, φ) when rendered, degrees
``fixation_error``  (n, 2) float32 angle between each gaze and the line from that eye to the target, degrees
``progress``        (n,) float32 the share ``s`` of the way from the start posture to the target's
``qpos``            (n, nq) float64 the whole MuJoCo ``qpos`` rendered (sphere and eyes included)
``seed``            (n,) uint32 the render seed of the ONVs

Chunk ``k`` comes from ``numpy.random.default_rng([seed, k])`` alone, so a killed run resumes
from its last complete chunk and equals an uninterrupted one byte for byte; the store, resume
logic and chunk writer are the foveation data's (:mod:`biolab.data.store`).
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body.groups import LIMBS, check_limb
from ..errors import BiolabError, check_range
from . import store

#: Complexes with a point end effector (the four limbs), and the limb vision DNNs' defaults.
COMPLEXES = LIMBS
DEFAULTS = dict(chunk=128, spp=1, saccades=3, perturb_deg=10.0)
#: The target must lie this far inside both eyes' joint ranges (degrees) to be drawn.
EYE_MARGIN_DEG = 2.0
#: Target draws per sample before giving up (about a third of every limb's draws are foveatable).
ATTEMPTS = 400
LABEL_DEFINITION = ("(dx, dy, dz) = end effector (site_xpos of the complex's end-effector site) minus the "
                    "target sphere's centre, metres, MuJoCo world frame (z up)")

LAYOUT = store.Layout(
    format="biolab.limb/1",
    arrays={
        "onv": (lambda f: (2, f["onv"]), "float16"),
        "label": (lambda f: (3,), "float32"),
        "target": (lambda f: (3,), "float32"),
        "effector": (lambda f: (3,), "float32"),
        "eyes": (lambda f: (2, 3), "float32"),
        "gaze": (lambda f: (2, 2), "float32"),
        "fixation_error": (lambda f: (2,), "float32"),
        "progress": (lambda f: (), "float32"),
        "qpos": (lambda f: (f["nq"],), "float64"),
        "seed": (lambda f: (), "uint32"),
    },
    identity=("format", "complex", "features", "chunk", "seeds", "spp", "foveation", "layout", "bridge", "body"),
    compressed="onv",
    make="biolab synth limb --complex left_arm --n N -o",
)


@dataclass(frozen=True)
class LimbSynthConfig:
    """Everything a limb vision dataset's content depends on (stored in its attrs).

    Attributes
    ----------
    complex:
        ``left_arm``, ``right_arm``, ``left_leg`` or ``right_leg``.
    seed:
        Data seed: chunk k's samples come from ``(seed, k)``.
    chunk:
        Samples per chunk.
    spp:
        Samples per photoreceptor (1, as the live control loop renders; more average the lighting).
    foveation:
        ``None`` (ideal foveation) or ``(left model file or None, right model file or None)``:
        trained foveation DNNs turn those eyes.
    saccades, perturb_deg:
        With foveation DNNs: saccades per sample, and the largest angle by which each eye's start
        gaze misses the target.
    """

    complex: str = "left_arm"
    seed: int = 0
    chunk: int = DEFAULTS["chunk"]
    spp: int = DEFAULTS["spp"]
    foveation: tuple | None = None
    saccades: int = DEFAULTS["saccades"]
    perturb_deg: float = DEFAULTS["perturb_deg"]

    def __post_init__(self):
        check_limb(self.complex, "limb vision")
        check_range("synth limb", "seed", self.seed, 0, 2**63 - 1, integer=True)
        check_range("synth limb", "chunk", self.chunk, 1, 1 << 16, integer=True)
        check_range("synth limb", "spp", self.spp, 1, 4096, integer=True)
        check_range("synth limb", "saccades", self.saccades, 1, 100, integer=True)
        check_range("synth limb", "perturb_deg", self.perturb_deg, 0.0, 40.0)
        if self.foveation is not None:
            fov = tuple(None if p in (None, "") else str(p) for p in self.foveation)
            if len(fov) != 2 or fov == (None, None):
                raise BiolabError("synth limb: --foveation takes MODEL_LEFT,MODEL_RIGHT (one may be empty: that "
                                  "eye is turned ideally)")
            for p in fov:
                if p is not None and not Path(p).is_file():
                    raise BiolabError(f"synth limb: no foveation model file at {p}; train one with "
                                      "`biolab train foveation DATA -o OUT`")
            object.__setattr__(self, "foveation", fov)

    def foveation_identity(self) -> dict:
        """What the gaze depends on: the mode, and with DNNs their contents (not their paths)."""
        if self.foveation is None:
            return {"mode": "ideal"}
        return {"mode": "dnn", "sha256": [None if p is None else store.file_sha256(p) for p in self.foveation],
                "saccades": self.saccades, "perturb_deg": self.perturb_deg}

    def attrs(self, body, features: int) -> dict:
        """The dataset attrs (format above) for ``features`` values per ONV."""
        from ..bridge import DEFAULTS as BRIDGE
        from ..eye import Eye

        eye = Eye()
        return {"format": LAYOUT.format, "complex": self.complex, "chunk": self.chunk,
                "features": {"onv": features, "nq": int(body.model.nq)}, "eyes": ["left", "right"],
                "seeds": {"data": self.seed}, "spp": self.spp, "foveation": self.foveation_identity(),
                "foveation_models": list(self.foveation or []),
                "layout": {"name": eye.layout, "params": dict(eye.layout_params), "seed": eye.seed},
                "bridge": json.loads(json.dumps(BRIDGE)), "body": {"nq": int(body.model.nq), "ngeom": int(body.model.ngeom)},
                "eye_margin_deg": EYE_MARGIN_DEG, "label_definition": LABEL_DEFINITION, "label_units": "m",
                "code_version": store.code_version(), "onv_dtype": "float16"}


def _limits(body) -> dict:
    """Each eye joint's range in degrees, (side, angle) → (lo, hi)."""
    m = body.model
    return {k: np.degrees(m.jnt_range[j]) for k, j in body.eye_joints.items()}


def _clip(side: str, theta: float, phi: float, limits: dict) -> tuple[float, float]:
    """(θ, φ) clipped to the eye's joint ranges, rounded inwards so that set_gaze's range check passes."""
    out = []
    for a, v in (("theta", theta), ("phi", phi)):
        lo, hi = limits[(side, a)]
        out.append(float(np.clip(v, np.ceil(lo * 1e6) / 1e6, np.floor(hi * 1e6) / 1e6)))
    return out[0], out[1]


def foveatable(body, target, margin: float = EYE_MARGIN_DEG) -> bool:
    """Whether both eyes can turn onto the world point ``target`` with ``margin`` degrees to spare."""
    limits = _limits(body)
    for eye in body.eyes():
        angles = eye.angles_to(target)
        for a, v in zip(("theta", "phi"), angles):
            lo, hi = limits[(eye.side, a)]
            if not lo + margin <= v <= hi - margin:
                return False
    return True


def fixation_errors(body, target) -> np.ndarray:
    """(2,) angle between each eye's gaze (+z of its pose) and the line from it to ``target``, degrees."""
    out = []
    for eye in body.eyes():
        pose = eye.to_world()
        to = np.asarray(target, float) - pose[:3, 3]
        cos = np.dot(pose[:3, 2], to) / np.linalg.norm(to)
        out.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.array(out)


def draw_articulation(body, complex: str, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Pose ``body``: a foveatable reachable target, the limb part of the way there (module docstring).

    Returns
    -------
    (numpy.ndarray, float)
        The target (m, world) and the share ``s`` of the way from the start posture to the
        target's. ``body.data`` holds the posture (``mj_forward`` has run); the sphere and the
        eyes are not set here.
    """
    from ..control.evaluate import draw_posture
    from ..control.workspace import satisfy_joint_equalities

    m, d = body.model, body.data
    g = body.group(complex)
    for _ in range(ATTEMPTS):
        try:
            draw_posture(body, complex, rng)
        except BiolabError:     # no posture clear of contacts this time (legs): draw again
            continue
        target = d.site_xpos[g.end_effector_site].copy()
        if foveatable(body, target):
            break
    else:
        raise BiolabError(f"synth limb: no {complex} target within the eyes' range in {ATTEMPTS} draws")
    q_target = d.qpos.copy()
    for _ in range(ATTEMPTS):
        try:
            draw_posture(body, complex, rng)
            break
        except BiolabError:
            continue
    else:
        raise BiolabError(f"synth limb: no {complex} start posture clear of contacts in {ATTEMPTS} draws")
    share = float(rng.uniform())
    adr = m.jnt_qposadr[g.joints]
    d.qpos[adr] += share * (q_target[adr] - d.qpos[adr])
    satisfy_joint_equalities(m, d)
    return target, share


class FoveationDNNs:
    """Trained foveation DNNs turning the body's eyes onto a target by saccades.

    Parameters
    ----------
    paths:
        ``(left model file or None, right model file or None)``; an eye without one is turned
        ideally (:func:`biolab.reaching.episode.look_at`'s angles).
    """

    def __init__(self, paths):
        from ..train import load_model

        self.models = {}
        for side, path in zip(("left", "right"), paths):
            if path is None:
                continue
            model = load_model(path)
            trained = model.meta.get("eye")
            attrs = model.meta.get("dataset_attrs", {})
            if trained != side or attrs.get("format") != store.FORMAT:
                raise BiolabError(f"{path} is not a {side}-eye foveation DNN (trained for {trained!r} on "
                                  f"{attrs.get('format')!r}); give MODEL_LEFT,MODEL_RIGHT")
            self.models[side] = model

    def check_retina(self, eye) -> None:
        """Refuse models trained on another retina than the body's eyes'."""
        for side, model in self.models.items():
            a = model.meta["dataset_attrs"]
            if (a.get("layout"), a.get("layout_params") or {}, a["seeds"]["retina"]) != \
                    (eye.layout, dict(eye.layout_params), eye.seed):
                raise BiolabError(f"the {side} foveation DNN was trained on retina {a.get('layout')!r} seed "
                                  f"{a['seeds']['retina']}, the body's eyes have {eye.layout!r} seed {eye.seed}")

    def foveate(self, body, target, render, perturb, saccades: int) -> None:
        """Start each eye with a model off the target, then saccade ``saccades`` times.

        Parameters
        ----------
        body:
            The :class:`~biolab.body.Body`, its eyes turned here (``set_gaze``, within their ranges).
        target:
            The world point to foveate (m).
        render:
            ``render()`` → both eyes' current ONVs (2, F) of the live scene.
        perturb:
            (2, 2) (Δθ, Δφ) degrees per eye added to the ideal start gaze (eyes without a model
            are turned onto the target exactly).
        saccades:
            How many times each network's output turns its eye.
        """
        import torch

        limits = _limits(body)
        angles = {e.side: e.angles_to(target) for e in body.eyes()}
        for i, side in enumerate(("left", "right")):
            start = np.add(angles[side], perturb[i]) if side in self.models else angles[side]
            body.set_gaze(*_clip(side, *start, limits), side=side)
        for _ in range(saccades):
            onv = render()
            eyes = {e.side: e for e in body.eyes()}
            for i, side in enumerate(("left", "right")):
                if side not in self.models:
                    continue
                with torch.no_grad():
                    x = torch.from_numpy(np.asarray(onv[i], dtype=np.float32))[None]
                    dtheta, dphi = self.models[side](x)[0].tolist()
                e = eyes[side]
                body.set_gaze(*_clip(side, e.theta + dtheta, e.phi + dphi, limits), side=side)


class LimbSampler:
    """Makes limb vision samples of one configuration: one body, one scene, one renderer.

    Parameters
    ----------
    cfg:
        The :class:`LimbSynthConfig`.
    body:
        A :func:`~biolab.body.build_body` body to reuse (default: a new one).
    """

    def __init__(self, cfg: LimbSynthConfig, body=None):
        from ..body import build_body
        from ..bridge import BodyScene

        self.cfg = cfg
        self.body = body or build_body()
        b = self.body
        self.scene = BodyScene(b.model, b.data, b.geom_parts)
        self.renderer = self.scene.renderer(b.eyes(), spp=cfg.spp)
        self.features = self.renderer.retinas[0].n * (3 if self.renderer.mode == "rgb" else 1)
        self.dnns = None
        if cfg.foveation is not None:
            self.dnns = FoveationDNNs(cfg.foveation)
            self.dnns.check_retina(b.eyes()[0])

    def attrs(self) -> dict:
        return self.cfg.attrs(self.body, self.features)

    def for_config(self, cfg: LimbSynthConfig) -> "LimbSampler":
        """A sampler of ``cfg`` sharing this one's body, scene and compiled kernels where it can
        (same spp and foveation: another seed, chunk or complex)."""
        if (cfg.spp, cfg.foveation) != (self.cfg.spp, self.cfg.foveation):
            return LimbSampler(cfg, self.body)
        other = copy.copy(self)
        other.cfg = cfg
        return other

    def render(self, seed: int, out: np.ndarray | None = None) -> np.ndarray:
        """Both eyes' ONVs (2, F) of the body's current state (pose sync, one kernel call)."""
        self.scene.sync()
        poses = np.stack([e.to_world() for e in self.body.eyes()])
        return self.renderer.render_array(poses, seed=int(seed), out=out)

    def chunk(self, k: int, rows: int | None = None, on_sample=None) -> dict:
        """Chunk ``k``'s arrays: its first ``rows`` samples (all ``cfg.chunk`` by default)."""
        from ..reaching.episode import look_at, show_target

        cfg, body = self.cfg, self.body
        d = body.data
        g = body.group(cfg.complex)
        rng = np.random.default_rng([cfg.seed, k])
        m = cfg.chunk if rows is None else rows
        features = {"onv": self.features, "nq": int(body.model.nq)}
        out = {name: np.zeros((m, *shape(features)), dtype=dtype)
               for name, (shape, dtype) in LAYOUT.arrays.items()}
        for i in range(m):
            target, share = draw_articulation(body, cfg.complex, rng)
            # Drawn whatever the mode, so that ideal and DNN-foveated sets of a seed share their scenes.
            psi = cfg.perturb_deg * np.sqrt(rng.uniform(size=2))
            alpha = rng.uniform(0, 2 * np.pi, size=2)
            perturb = np.stack([psi * np.cos(alpha), psi * np.sin(alpha)], axis=1)
            seeds = rng.integers(0, 2**32, size=cfg.saccades + 1)
            show_target(body, target)
            if self.dnns is None:
                look_at(body, target)
            else:
                it = iter(seeds[1:])
                self.dnns.foveate(body, target, lambda: self.render(next(it)), perturb, cfg.saccades)
            self.render(seeds[0], out=out["onv"][i])
            eyes = body.eyes()
            out["effector"][i] = d.site_xpos[g.end_effector_site]
            out["target"][i] = target
            out["label"][i] = d.site_xpos[g.end_effector_site] - target
            out["eyes"][i] = [e.to_world()[:3, 3] for e in eyes]
            out["gaze"][i] = [(e.theta, e.phi) for e in eyes]
            out["fixation_error"][i] = fixation_errors(body, target)
            out["progress"][i] = share
            out["qpos"][i] = d.qpos
            out["seed"][i] = seeds[0]
            if on_sample:
                on_sample()
        return out


def synthesize_limb(out, n: int, cfg: LimbSynthConfig = LimbSynthConfig(), progress: bool = True,
                    sampler: LimbSampler | None = None) -> Path:
    """Make (or resume, or extend) the limb vision dataset of ``n`` samples at ``out``.

    Parameters
    ----------
    out:
        The dataset folder (new, empty, or an earlier run's with the same ``cfg``).
    n:
        Samples wanted in total.
    cfg:
        The synthesis configuration.
    progress:
        Show a tqdm bar (samples, rate, ETA).
    sampler:
        A :class:`LimbSampler` of ``cfg`` to reuse (its body, scene and kernels).

    Returns
    -------
    Path
        ``out``; ``attrs["n"] >= n`` on return.
    """
    from tqdm.auto import tqdm

    n = check_range("synth limb", "n", n, 1, 10**8, integer=True)
    sampler = sampler or LimbSampler(cfg)
    if sampler.cfg != cfg:
        raise BiolabError("synth limb: the sampler was made for another configuration")
    group, done = store.create_or_resume(out, n, sampler.attrs(), LAYOUT)
    if done >= n:
        return Path(out)
    first = done // cfg.chunk        # a partial last chunk of an earlier, smaller run is redone
    bar = tqdm(total=n, initial=first * cfg.chunk, unit="sample", desc=f"synth limb {cfg.complex}",
               disable=not progress, smoothing=0.1)
    writer = store.ChunkWriter(group)
    try:
        for k in range(first, -(-n // cfg.chunk)):
            rows = min(cfg.chunk, n - k * cfg.chunk)
            writer.put(k, sampler.chunk(k, rows, on_sample=lambda: bar.update(1)), k * cfg.chunk + rows)
    finally:
        # On an interrupt the chunk in flight still completes (and is committed) before exiting.
        writer.close()
        bar.close()
    return Path(out)
