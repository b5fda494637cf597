"""Rendering ONVs: many eyes and poses, one kernel."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..backend import is_spectral, use_variant
from ..errors import BiolabError, check_range
from ..eye import Eye
from .optic_nerve import OpticNerve
from .scene import load_scene


class RetinaRenderer:
    """Renders the ONVs of a fixed number of views of one scene.

    The views' retinas and optics are fixed when the renderer is made; their poses change with
    every :meth:`render` call without a new kernel (the poses are opaque data). A renderer with
    another number of views compiles its own kernel once.

    Parameters
    ----------
    scene:
        A scene name, XML path, dict or ``mi.Scene`` (see :func:`load_scene`).
    eyes:
        The views: a sequence of :class:`~biolab.eye.Eye` (e.g. ``Binocular()``). All must share
        the number of photoreceptors and the optics.
    spp:
        Samples (rays) per photoreceptor, in [1, 65536].
    variant:
        Mitsuba variant or mode (``"rgb"``, ``"spectral"``); default: the active one.
    frozen:
        Replay a frozen ``mi.render`` (``dr.freeze``) instead of tracing it afresh at every
        call (the attribute of the same name; default False: traced).

        Mitsuba traces its whole integrator in Python and C++ on every call, even when the
        kernel comes from the cache: 1.7 ms of a 3.6 ms frame of the cannon's two retinas, and
        12 ms of a 200 ms synthesis chunk. A frozen function records the kernel launches once
        and replays them with the current inputs. The replay follows what Dr.Jit traverses in
        the scene and the sensor: new poses and seeds, moved and resized shapes, BSDF values,
        a mesh's vertex positions and its rebuilt BVH (the same ONVs to the bit over 60 calls;
        ``tests/test_sensor.py``, ``tests/test_bridge.py``). It does **not** follow a mesh's
        attributes: after new vertex colours it read freed memory (NaNs, 1e31); call
        :meth:`record_again` after changing such data (:class:`~biolab.bridge.BodyScene` does
        in ``set_activation``). Hence opt-in, where the lab owns every change of the scene:
        the body scene's renderer and the foveation synthesis. Spectral variants always
        trace: Dr.Jit 1.5 refuses their replay (a VarType mismatch while it updates the
        sensor's inputs). Traced against frozen: ``benchmarks/bench_bridge.py``,
        ``benchmarks/bench_cannon_variants.py --pair render``.
    """

    def __init__(self, scene, eyes: Sequence[Eye], spp: int = 4, variant: str | None = None,
                 frozen: bool = False):
        import mitsuba as mi

        self.variant = use_variant(variant)
        self.scene = load_scene(scene)
        self.eyes = _check_eyes(eyes)
        self.spp = check_range("render", "spp", spp, 1, 65536, integer=True)
        self.mode = "spectral" if is_spectral() else "rgb"
        first = self.eyes[0]
        keys, retinas, index = {}, [], []
        for eye in self.eyes:
            key = (eye.layout, repr(sorted(eye.layout_params.items())), eye.seed, eye.side, eye.radius_mm)
            if key not in keys:
                keys[key] = len(retinas)
                retinas.append(self._retina(eye))
            index.append(keys[key])
        if len({r.n for r in retinas}) != 1:
            raise BiolabError("all eyes rendered together need the same number of photoreceptors; "
                              f"got {sorted({r.n for r in retinas})}")
        self.retinas = retinas
        self.retina_index = np.asarray(index, dtype=np.uint32)
        self.sensor = mi.load_dict({
            "type": "retina", "views": len(self.eyes), "layout": first.layout, "seed": first.seed,
            "eye": first.side, "radius": first.radius_mm, "optics": first.optics,
            **{f"layout_{k}": v for k, v in first.layout_params.items()},
            **{f"optics_{k}": v for k, v in first.optics_params.items()},
            "sampler": {"type": "independent", "sample_count": self.spp},
        })
        self.sensor.set_retinas(retinas)
        self._film_index = (None, None)     # (film shape, its ONV gather index), made on first use
        self.frozen = bool(frozen)
        self._frozen_render = _frozen_render()
        self.set_eyes(self.eyes)

    def _retina(self, eye: Eye):
        if self.mode != "spectral" or eye.retina.classes is not None:
            return eye.retina
        from ..retina import assign_classes

        return assign_classes(eye.retina, seed=eye.seed)

    def set_eyes(self, eyes: Sequence[Eye]) -> None:
        """New poses for the views (same count, retinas and optics as at construction).

        The optics' controls (pupil diameter, accommodation) may change with the eyes'
        ``optics_params``; they take effect without recompiling. Every eye of a renderer shares
        one optics (:func:`_check_eyes`).
        """
        eyes = _check_eyes(eyes)
        if len(eyes) != len(self.eyes):
            raise BiolabError(f"this renderer renders {len(self.eyes)} views; got {len(eyes)} eyes "
                              f"(make another RetinaRenderer for another batch size)")
        for old, new in zip(self.eyes, eyes):
            if (old.layout, old.seed, old.side, old.optics) != (new.layout, new.seed, new.side, new.optics):
                raise BiolabError("set_eyes changes poses and optics controls only; make a new "
                                  "RetinaRenderer to change an eye's layout, seed, side or optics")
        changed = {k: v for k, v in eyes[0].optics_params.items()
                   if self.eyes[0].optics_params.get(k) != v}
        changed.update({k: None for k in self.eyes[0].optics_params if k not in eyes[0].optics_params})
        if changed:
            self._set_controls(changed)
        self.eyes = eyes
        self.sensor.set_poses(np.stack([e.to_world() for e in eyes]), self.retina_index)
        self._posed_from_eyes = True

    def record_again(self) -> None:
        """Drop the frozen render's recordings: the next :meth:`render` records afresh. Call it
        after changing scene data the replay does not follow (:attr:`frozen`), such as a mesh's
        attributes (vertex colours)."""
        self._frozen_render.clear()

    def _set_controls(self, changed: dict) -> None:
        # One optics serves every view, so only its controls (pupil, accommodation) may change,
        # and they change as data through traverse: the same kernel renders the new values.
        import mitsuba as mi

        controls = self.sensor.optics.controls()
        fixed = sorted(k for k, v in changed.items() if k not in controls or v is None)
        if fixed:
            raise BiolabError(f"optics parameters {', '.join(fixed)} are not controls of "
                              f"{self.sensor.optics.name!r} (its controls: {', '.join(controls) or 'none'}); "
                              "make a new RetinaRenderer to change them")
        params = mi.traverse(self.sensor)
        for key, value in changed.items():
            params[f"optics_{key}"] = float(value)
        params.update()

    def render_array(self, poses=None, seed: int = 0, out: np.ndarray | None = None) -> np.ndarray:
        """ONVs only, ``(B, F)`` float32, of the views posed by ``poses`` ``(B, 4, 4)``.

        The fast path of batch pipelines (training-data synthesis) and control loops: the eyes
        are those of the renderer with new world poses (as :func:`biolab.eye.poses` makes
        them), or as last posed for ``poses=None`` (by :meth:`set_eyes`), and no
        :class:`OpticNerve` (chief rays, metadata) is built. After new ``poses`` a later
        :meth:`render` poses the views from its eyes again. ``out``, a ``(b, F)`` array of any
        float dtype with ``b <= B``, receives the first ``b`` views instead (the film is
        reordered and converted in one pass; returned).
        """
        if poses is not None:
            self.sensor.set_poses(poses, self.retina_index)
            self._posed_from_eyes = False
        return self._onv(seed, out)

    def render(self, eyes: Sequence[Eye] | None = None, seed: int = 0) -> OpticNerve:
        """Render every view's ONV; ``eyes`` optionally gives new poses first.

        Parameters
        ----------
        eyes:
            New poses for the views (see :meth:`set_eyes`).
        seed:
            Sampler seed; the same seed gives the same ONVs.
        """
        if eyes is not None:
            self.set_eyes(eyes)
        elif not self._posed_from_eyes:
            self.set_eyes(self.eyes)
        onv = self._onv(seed)
        origins, directions = self.chief_rays()
        return OpticNerve(onv, [self.retinas[i] for i in self.retina_index], origins, directions,
                          np.stack([e.to_world() for e in self.eyes]), [e.side for e in self.eyes],
                          self.mode, {"variant": self.variant, "spp": self.spp, "seed": seed,
                                      "optics": self.eyes[0].optics})

    def _onv(self, seed: int, out: np.ndarray | None = None) -> np.ndarray:
        import mitsuba as mi

        use_variant(self.variant)
        seed = check_range("render", "seed", seed, 0, 2**32 - 1, integer=True)
        if self.scene.integrator() is None:
            # mi.render would raise a bare Exception (a traceback on the command line).
            raise BiolabError("the scene has no integrator; add one, e.g. <integrator type=\"direct\"/> "
                              "in XML or 'integrator': {'type': 'direct'} in a scene dict")
        import drjit as dr

        width = self.retinas[0].n * (3 if self.mode == "rgb" else 1)
        if out is not None and (out.ndim != 2 or len(out) > len(self.eyes) or out.shape[1] != width):
            raise BiolabError(f"out has shape {out.shape}; it must be (b <= {len(self.eyes)}, {width})")
        if self.frozen and self.mode == "rgb":
            img = _interruptible(self._frozen_render, self.scene, self.sensor, self.spp, mi.UInt32(seed))
        else:
            img = mi_render(self.scene, sensor=self.sensor, spp=self.spp, seed=seed)
        # The film's (view, photoreceptor, channel) values reordered into ONVs by one gather in
        # Dr.Jit, and narrowed there when the caller stores float16: the same values as a numpy
        # transpose and cast, without a strided pass over the film (this saved 13% of a
        # synthesis chunk's render time).
        onv = dr.gather(mi.Float, img.array, self._onv_index(img.shape))
        if out is not None and out.dtype == np.float16:
            onv = dr.float16_array_t(mi.Float)(onv)
        onv = np.asarray(onv).reshape(len(self.eyes), width)
        if out is None:
            return onv
        out[:] = onv[:len(out)]
        return out

    def _onv_index(self, film_shape) -> "mi.UInt32":
        """Film offsets of each ONV value: channel-major RGB, or each photoreceptor's own class."""
        import mitsuba as mi

        if self._film_index[0] != tuple(film_shape):
            b, n, c = film_shape
            base = (np.arange(b)[:, None] * n + np.arange(n)[None]) * c           # (B, N) pixel offsets
            if self.mode == "rgb":
                idx = base[:, None, :] + np.arange(3)[None, :, None]              # (B, 3, N)
            else:
                idx = base + np.stack([self.retinas[i].classes for i in self.retina_index])
            self._film_index = (tuple(film_shape), mi.UInt32(idx.reshape(-1).astype(np.uint32)))
        return self._film_index[1]

    def chief_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """(B, N, 3) world origins and directions of the rays through the pupil centre."""
        import drjit as dr
        import mitsuba as mi

        b, n = len(self.eyes), self.retinas[0].n
        idx = dr.arange(mi.UInt32, b * n)
        o, d, _, _ = self.sensor.rays(idx // n, idx % n, mi.Point2f(0.5, 0.5), mi.Spectrum(550.0) if
                                      self.mode == "spectral" else [], True)
        # Widen to float64 and interleave xyz (order "F": x, y, z of a ray side by side) inside
        # one kernel, so numpy gets (B, N, 3) with a free reshape: the same values as
        # transposing and converting in numpy, about 3x faster (benchmarks/README.md).
        o, d = dr.ravel(mi.Point3d(o), order="F"), dr.ravel(mi.Vector3d(d), order="F")
        dr.eval(o, d)
        return o.numpy().reshape(b, n, 3), d.numpy().reshape(b, n, 3)


def mi_render(scene, **kwargs):
    """``mi.render(scene, **kwargs)``, with a Ctrl-C raised as the :class:`KeyboardInterrupt` it is.

    Dr.Jit wraps a Ctrl-C that lands inside mi.render's custom operation in one RuntimeError or
    more (one per argument being processed); unwrapped, long jobs stop cleanly with their resume
    message instead of a traceback.
    """
    import mitsuba as mi

    return _interruptible(mi.render, scene, **kwargs)


def _interruptible(render, *args, **kwargs):
    """``render(*args, **kwargs)`` with a Ctrl-C unwrapped from Dr.Jit's RuntimeErrors (:func:`mi_render`)."""
    try:
        return render(*args, **kwargs)
    except RuntimeError as exc:
        cause = exc
        while cause is not None and not isinstance(cause, KeyboardInterrupt):
            cause = cause.__cause__
        if cause is not None:
            raise KeyboardInterrupt from None
        raise


#: Input configurations a renderer's frozen render keeps (an LRU; each is a set of kernels).
FROZEN_CONFIGURATIONS = 4


def _frozen_render():
    """A frozen ``mi.render(scene, sensor, spp, seed)`` of its own (:attr:`RetinaRenderer.frozen`).

    The scene and the sensor are arguments, so that freezing traverses them for their variables
    (poses, vertices, the BVH) at each call; ``spp`` is part of the configuration, ``seed`` a
    ``UInt32`` (data, not a new recording per seed)."""
    import drjit as dr
    import mitsuba as mi

    def render(scene, sensor, spp, seed):
        return mi.render(scene, sensor=sensor, spp=spp, seed=seed)

    return dr.freeze(render, limit=FROZEN_CONFIGURATIONS)


def _check_eyes(eyes) -> list[Eye]:
    eyes = [eyes] if isinstance(eyes, Eye) else list(eyes)
    if not eyes or not all(isinstance(e, Eye) for e in eyes):
        raise BiolabError("eyes must be one biolab.Eye or a non-empty sequence of them (e.g. biolab.Binocular())")
    if len({(e.optics, repr(sorted(e.optics_params.items()))) for e in eyes}) != 1:
        raise BiolabError("all eyes rendered together must share one optics model and its parameters")
    return eyes


def render_onv(scene, eyes: Sequence[Eye] | Eye, spp: int = 4, seed: int = 0,
               variant: str | None = None) -> OpticNerve:
    """Render the ONVs of ``eyes`` looking at ``scene`` (one call, one kernel).

    Parameters
    ----------
    scene:
        A scene name (``"foveation"``), XML path, dict or ``mi.Scene``.
    eyes:
        One :class:`~biolab.eye.Eye` or several (``biolab.Binocular()``).
    spp, seed, variant:
        Samples per photoreceptor, sampler seed, Mitsuba variant or mode.

    Returns
    -------
    OpticNerve
    """
    return RetinaRenderer(scene, eyes, spp=spp, variant=variant).render(seed=seed)
