"""The cannon loop's own vision frames as limb vision training data (``biolab run cannon --limb-frames DIR``).

The limb vision DNNs learn from :mod:`biolab.data.limb`'s samples: a still red sphere at a
reachable target, both eyes foveating it, the limb part of the way there. In the cannon loop they
see what those samples never show (a ball in flight, the limb in its ready posture or reaching,
the eyes pursuing), and are two to four times as far off (``docs/cannon.md``, "The limb vision
DNNs in the loop"). A DAgger round (Ross et al. 2011) closes that gap with data from the loop's
own situations: :class:`LimbFrames` records, every vision frame, each limb whose end effector is
within ``radius_m`` of the ball in flight, with the frame's ONVs of both eyes and the label the
limb vision DNNs estimate, end effector − ball. ``biolab train limb DIR/<limb> --init MODEL``
then fine-tunes a trained network on them (:func:`biolab.train.fit`'s ``init_model``).

One dataset per limb, ``DIR/<limb>/``, in the ``biolab.limb/1`` format of :mod:`biolab.data.limb`
(so :class:`biolab.train.LimbData` reads it), with these differences, recorded in its attrs
(``source: "cannon"``): ``target`` is the ball's centre, ``progress`` is NaN (no articulation is
drawn), ``seed`` is 0 (the ONVs come from the loop's own render stream), and ``shots`` counts the
shots whose frames are complete. A shot's frames are written and committed when it ends, before
the run records the shot (:func:`biolab.cannon.run_cannon`), so a killed run resumed in the same
folders neither loses nor duplicates a frame: a shot already recorded is skipped.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..body.groups import LIMBS
from ..errors import BiolabError, check_range
from . import store
from .limb import LAYOUT, fixation_errors

#: Record a limb's frame while the ball is within this distance of its end effector (m): wider
#: than the 0.5 m within which the loop's tracker takes the networks' estimates
#: (:data:`biolab.cannon.loop.LIMB_VISION_RANGE_M`), so the networks also learn the approach.
RADIUS_M = 0.8
LABEL_DEFINITION = ("(dx, dy, dz) = end effector (site_xpos of the complex's end-effector site) minus the "
                    "cannon ball's centre in flight, metres, MuJoCo world frame (z up)")


class LimbFrames:
    """Records a cannon loop's vision frames near each limb as limb vision datasets (module docstring).

    Parameters
    ----------
    out:
        The folder of the four datasets (``out/<limb>/``); new, or an earlier recording of the
        same loop configuration (``identity``), which is continued.
    loop:
        The :class:`biolab.cannon.CannonLoop` whose frames are recorded (its body, eyes and spp).
    identity:
        What the frames depend on besides the body and retina (the loop's configuration and its
        models' digests): a recording made with another is refused.
    radius_m:
        A limb's frame is recorded while the ball is within this distance of its end effector.
    chunk:
        Rows per zarr chunk of the datasets.
    """

    def __init__(self, out, loop, identity: dict, radius_m: float = RADIUS_M, chunk: int = 128):
        from ..bridge import DEFAULTS as BRIDGE

        self.out, self.loop = Path(out), loop
        self.radius_m = check_range("limb frames", "radius_m", radius_m, 0.05, 5.0)
        chunk = check_range("limb frames", "chunk", chunk, 1, 1 << 16, integer=True)
        body = loop.body
        eye = body.eyes(**loop.eye_params)[0]
        self._pending: dict[str, list[dict]] = {name: [] for name in LIMBS}
        self._attrs = {
            "format": LAYOUT.format, "chunk": chunk, "eyes": ["left", "right"], "seeds": {"data": int(loop.seed)},
            "spp": int(loop.spp), "foveation": {"mode": "cannon", "loop": json.loads(json.dumps(identity, default=str)),
                                           "radius_m": self.radius_m},
            "foveation_models": [], "layout": {"name": eye.layout, "params": dict(eye.layout_params), "seed": eye.seed},
            "bridge": json.loads(json.dumps(BRIDGE)), "body": {"nq": int(body.model.nq), "ngeom": int(body.model.ngeom)},
            "label_definition": LABEL_DEFINITION, "label_units": "m", "code_version": store.code_version(),
            "onv_dtype": "float16", "source": "cannon", "radius_m": self.radius_m}
        self._features: int | None = None      # values per ONV, from the first frame
        self._groups: dict[str, object] = {}
        for name in LIMBS:                      # an earlier recording continues only if it is this loop's
            path = self.out / name
            if path.exists() and any(path.iterdir()):
                features = store.open_dataset(path, layout=LAYOUT).attrs.get("features", {}).get("onv")
                self._group(name, int(features or 0))
                self._features = self._features or features

    def _group(self, name: str, features: int):
        """The limb's dataset, made on its first frame (the ONV size is known then) or reopened."""
        group = self._groups.get(name)
        if group is None:
            attrs = {**self._attrs, "complex": name, "features": {"onv": features, "nq": int(self.loop.body.model.nq)}}
            path = self.out / name
            fresh = not (path.exists() and any(path.iterdir()))
            group, _ = store.create_or_resume(path, 0, attrs, LAYOUT)
            if fresh:
                group.attrs["shots"] = 0
            self._groups[name] = group
        return group

    def shots_done(self) -> int:
        """Shots whose frames every limb's dataset holds (0 before any was recorded). Every
        dataset on disk is open here: the constructor opens the existing ones, :meth:`end_shot`
        makes the rest."""
        return min((int(g.attrs.get("shots", 0)) for g in self._groups.values()), default=0)

    def __call__(self, loop, shot, t: float, onv: np.ndarray) -> None:
        """One vision frame (the loop's ``recorder`` call): buffer each limb near the ball."""
        self._features = int(np.shape(onv)[-1])
        body = loop.body
        d = body.data
        flying = body.cannon.in_flight()
        if not flying:
            return
        ball = d.xpos[flying[0].body].copy()
        eyes = body.eyes(**loop.eye_params)
        for name in LIMBS:
            effector = d.site_xpos[body.group(name).end_effector_site].copy()
            if np.linalg.norm(effector - ball) > self.radius_m:
                continue
            self._pending[name].append({
                "onv": np.asarray(onv, dtype=np.float16), "label": effector - ball, "target": ball,
                "effector": effector, "eyes": [e.to_world()[:3, 3] for e in eyes],
                "gaze": [(e.theta, e.phi) for e in eyes], "fixation_error": fixation_errors(body, ball),
                "progress": np.nan, "qpos": d.qpos.copy(), "seed": 0})

    def end_shot(self, index: int) -> None:
        """Write and commit shot ``index``'s buffered frames to every limb's dataset (a shot
        already recorded, as after a resume, is dropped; one out of order is refused)."""
        pending, self._pending = self._pending, {name: [] for name in LIMBS}
        done = self.shots_done()
        if index < done:
            return
        if index != done:
            raise BiolabError(f"limb frames: {self.out} holds the frames of shots 0-{done - 1}; shot {index} "
                              "cannot follow them (record the shots in order, from the same run)")
        if self._features is None:
            raise BiolabError("limb frames: a shot ended before any vision frame was recorded; give the "
                              "recorder to the loop (loop.recorder) before it shoots")
        for name in LIMBS:
            rows = pending[name]
            group = self._group(name, self._features)
            n = int(group.attrs["n"])
            if rows:
                for key in LAYOUT.arrays:
                    arr = group[key]
                    arr.resize((n + len(rows), *arr.shape[1:]))
                    arr[n:n + len(rows)] = np.asarray([r[key] for r in rows], dtype=arr.dtype)
            group.attrs.update({"n": n + len(rows), "shots": index + 1})
