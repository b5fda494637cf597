"""How far the ball is from how large it looks: the familiar-size cue to depth.

The cannon fires one kind of ball, so its radius ``r`` is known, and the solid angle its image
covers on a retina, ``Ω = 2π (1 − cos ρ)`` with ``sin ρ = r / d``, gives its distance ``d``. Vergence
alone (:mod:`biolab.cannon.perception`) measures depth poorly far away: its error grows as d² over
the 63 mm baseline, about 1 m per degree at 2 m, and the ballistic tracker was sure of a flight
only 0.4-0.5 s before it arrived. The size of the image does not depend on the baseline: on the
loop's frames its per-frame distance error is 3-4% (median) at 0.5-3 m (docs/cannon.md).

What the retina sees of the ball
--------------------------------
At the loop's 1 spp the direct integrator gives each photoreceptor one light sample, and one on
the ball responds (red-ON above :data:`LIT_SHARE` of the window's peak) only when its sample found
light: of the disc's photoreceptors only 10-70% do. That share depends on how much of the ball's
visible half faces the sun, the *phase* of the ball as of the Moon: with ``φ`` the angle at the ball
between the eye and the sun, the lit share is ``s = a + b (1 + cos φ) / 2`` (``b`` the sunlit part,
``a`` the sky's). :meth:`FamiliarSize.calibrated` measures ``a`` and ``b`` by rendering the ball at
known places with the loop's own scene, lights and spp, as a child learns the size of a ball by
handling it; with one constant share instead the distance was off by up to 40%.

The measured solid angle is the sum, over the photoreceptors within :data:`WINDOW_DEG` of the
fovea that respond, of each one's solid angle (the spherical Voronoi cell of its direction; for
the default pinhole at the eye's centre, visual and retinal solid angles are equal, and for other
optics the calibration absorbs the magnification near the fovea). A frame counts for an eye only
when the eye is on the ball (the network's rotation below :data:`ON_BALL_DEG`) and the window's
peak response is at least :data:`MIN_PEAK_SHARE` of the calibration's: an arm in front of the ball
makes the cue overestimate the distance, which the tracker's robust loss absorbs.
"""

from __future__ import annotations

import numpy as np

from ..errors import BiolabError
from .perception import red_on

#: Photoreceptors within this eccentricity (deg) are searched for the ball (the ball at 0.3 m,
#: the nearest a reach meets it, has an angular radius of 8°).
WINDOW_DEG = 12.0
#: A photoreceptor is on the lit ball when its red-ON response exceeds this share of the peak.
LIT_SHARE = 0.05
#: An eye's measurement counts only when its network asks for less than this rotation (deg).
ON_BALL_DEG = 4.0
#: ... and its window's peak response is at least this share of the calibration's median peak.
MIN_PEAK_SHARE = 0.1
#: ... and at least this many photoreceptors respond.
MIN_LIT = 3
#: Calibration views (ball places) and the seed they are drawn from.
CALIBRATION_VIEWS, CALIBRATION_SEED = 48, 0x51E
#: Where calibration balls are put, from the eyes' midpoint: distance (m), azimuth and elevation
#: (deg) about the body's forward axis: where the cannon's balls are seen (on the loop's frames the
#: ball's elevation is -8° to 44°, 5th to 95th percentile; the phase depends on it).
CALIBRATION_RANGES = dict(distance_m=(0.5, 2.6), azimuth_deg=(-40.0, 40.0), elevation_deg=(-10.0, 45.0))
#: Scale of the calibration fit's robust loss (lit share): a view where a hand hides part of the
#: ball counts little.
CALIBRATION_LOSS_SCALE = 0.03


def calibration_points(body, center, forward, n: int = CALIBRATION_VIEWS, seed: int = CALIBRATION_SEED) -> np.ndarray:
    """(n, 3) world places for calibration balls: :data:`CALIBRATION_RANGES` about ``forward``
    (:func:`biolab.control.head.upright_forward`) from ``center`` (the eyes' midpoint)."""
    from ..control.head import gaze_direction

    rng = np.random.default_rng(seed)
    r = CALIBRATION_RANGES
    return np.array([np.asarray(center, float) + rng.uniform(*r["distance_m"])
                     * gaze_direction(body, rng.uniform(*r["azimuth_deg"]), rng.uniform(*r["elevation_deg"]), forward)
                     for _ in range(n)])


def photoreceptor_solid_angles(layout) -> np.ndarray:
    """(N,) solid angle (sr) of each photoreceptor of a :class:`biolab.retina.RetinaLayout`: the
    spherical Voronoi cell of its direction. The layout covers a cap; its mirror image across the
    cap's base closes the cells at the rim."""
    from scipy.spatial import SphericalVoronoi

    p = np.asarray(layout.points(), dtype=float)
    u = p / np.linalg.norm(p, axis=1, keepdims=True)
    cells = SphericalVoronoi(np.vstack([u, u * [1.0, 1.0, -1.0]]), 1.0)
    return cells.calculate_areas()[:len(u)]


def distance_for(solid_angle, radius: float):
    """Distance (m) at which a ball of ``radius`` covers ``solid_angle`` (sr); NaN beyond a hemisphere."""
    cos_rho = 1.0 - np.asarray(solid_angle, dtype=float) / (2.0 * np.pi)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where((cos_rho > 0) & (cos_rho < 1), radius / np.sqrt(1.0 - cos_rho ** 2), np.nan)


class FamiliarSize:
    """Each eye's distance to the ball from the solid angle of its image (module docstring).

    Parameters
    ----------
    eyes:
        The (left, right) :class:`biolab.eye.Eye` of the body (their retinas).
    radius:
        The ball's radius (m).
    sun:
        Direction the sunlight travels (world), or None for a scene lit by the sky alone.
    """

    def __init__(self, eyes, radius: float, sun=None):
        self.radius = float(radius)
        self.window = np.stack([np.asarray(e.retina.eccentricity_deg) < WINDOW_DEG for e in eyes])
        self.solid_angles = np.stack([photoreceptor_solid_angles(e.retina) for e in eyes])
        self.to_sun = None if sun is None else -np.asarray(sun, float) / np.linalg.norm(sun)
        self.lit_share = None          # (a, b) once calibrated
        self.peak = None
        self.samples = None            # the calibration's (phase, lit share) per eye and view

    def lit(self, onv: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per eye of (2, 3N) ONVs: the responding solid angle (sr), the window's peak response
        and the number of responding photoreceptors, each (2,)."""
        red = np.where(self.window, red_on(onv), 0.0)
        peak = red.max(axis=1)
        on = red > LIT_SHARE * peak[:, None]
        return (self.solid_angles * on).sum(axis=1), peak, on.sum(axis=1)

    def phase(self, directions: np.ndarray) -> np.ndarray:
        """(1 + cos φ) / 2 for lines of sight (2, 3) from the eyes to the ball: the share of the
        ball's visible half that faces the sun (0.5 without a sun: the term is then constant)."""
        if self.to_sun is None:
            return np.full(len(directions), 0.5)
        return 0.5 * (1.0 - np.asarray(directions, float) @ self.to_sun)

    def calibrate(self, views) -> "FamiliarSize":
        """Fit the lit share ``a + b (1 + cos φ) / 2`` to views of the ball at known distances.

        Parameters
        ----------
        views:
            Iterable of ``(onv, directions, distances)``: (2, 3N) ONVs of both eyes foveating the
            ball, their (2, 3) unit lines of sight to it and (2,) true distances (m).
        """
        x, y, peaks = [], [], []
        for onv, directions, distances in views:
            solid, peak, count = self.lit(onv)
            rho = np.arcsin(self.radius / np.asarray(distances, float))
            true = 2.0 * np.pi * (1.0 - np.cos(rho))
            ok = count >= MIN_LIT
            x.extend(self.phase(directions)[ok])
            y.extend((solid / true)[ok])
            peaks.extend(peak[ok])
        if len(y) < 4:
            raise BiolabError(f"familiar size: only {len(y)} calibration views saw the ball; the scene "
                              "needs light on the ball (sky > 0 or sun > 0) and the ball within the field")
        from scipy.optimize import least_squares

        x, y = np.asarray(x), np.asarray(y)
        if self.to_sun is None:
            x = np.zeros_like(x)        # no phase: the lit share is the constant a
        fit = least_squares(lambda c: c[0] + c[1] * x - y, [float(np.median(y)), 0.0], loss="cauchy",
                            f_scale=CALIBRATION_LOSS_SCALE)
        self.lit_share = (float(fit.x[0]), float(fit.x[1]) if self.to_sun is not None else 0.0)
        self.peak = float(np.median(peaks))
        self.samples = (x, y)
        return self

    @classmethod
    def calibrated(cls, body, scene, eyes, spp: int = 1, forward=None, points=None) -> "FamiliarSize":
        """The cue for ``body``'s cannon ball, calibrated by rendering it in ``scene``.

        Parameters
        ----------
        body, scene:
            The :class:`biolab.body.Body`, posed as it will be when the cue is used (the arms'
            ready posture: a hand may hide a calibration ball, which the robust fit absorbs),
            and its :class:`biolab.bridge.BodyScene`, whose lights the cue learns.
        eyes:
            Both eyes (``body.eyes(...)``, their retinas); each calibration view turns them onto
            the ball.
        spp:
            The samples per photoreceptor the cue will see (the lit share depends on it).
        forward:
            The body's forward axis (:func:`biolab.control.head.upright_forward`, computed if None).
        points:
            (n, 3) world places of the calibration balls (default :func:`calibration_points`).
        """
        import mujoco

        from ..control.head import upright_forward
        from ..reaching import show_target
        from .perception import sight_lines

        m, d = body.model, body.data
        sun = scene.config["sun_direction"] if scene.config["sun"] > 0 else None
        cue = cls(eyes, float(m.geom_size[body.cannon.balls[-1].geom, 0]), sun)
        center = sight_lines(eyes, np.zeros((2, 2)))[0].mean(axis=0)
        if points is None:
            points = calibration_points(body, center, upright_forward(body) if forward is None else forward)
        saved = d.qpos.copy(), d.qvel.copy()
        views = []
        try:
            for k, point in enumerate(np.asarray(points, float)):
                show_target(body, point)
                looking = [e.looking_at(point) for e in eyes]
                scene.sync()
                onv = scene.renderer(looking, spp).render(seed=k).onv
                origins, directions = sight_lines(looking, np.zeros((2, 2)))
                views.append((onv, directions, np.linalg.norm(point - origins, axis=1)))
        finally:        # the ball parked again, the body as it was
            d.qpos[:], d.qvel[:] = saved
            mujoco.mj_forward(m, d)
        return cue.calibrate(views)

    def __call__(self, onv: np.ndarray, directions: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """(2,) each eye's distance to the ball (m), NaN where the eye's frame does not count.

        Parameters
        ----------
        onv:
            (2, 3N) RGB ONVs of the frame.
        directions:
            (2, 3) unit lines of sight to the ball (:func:`biolab.cannon.perception.sight_lines`).
        delta:
            (2, 2) the networks' (Δθ, Δφ), degrees: how far each eye is from the ball.
        """
        if self.lit_share is None:
            raise BiolabError("familiar size: calibrate() it before use (CannonLoop does at its start)")
        solid, peak, count = self.lit(onv)
        a, b = self.lit_share
        share = np.maximum(a + b * self.phase(directions), 1e-3)
        d = distance_for(solid / share, self.radius)
        ok = (np.hypot(*np.asarray(delta, float).T) < ON_BALL_DEG) & (peak >= MIN_PEAK_SHARE * self.peak) \
            & (count >= MIN_LIT)
        return np.where(ok, d, np.nan)

    def plot(self, ax=None):
        """The calibration: each view's lit share against the phase (1 + cos φ)/2, and the fit.
        Returns the matplotlib axes (a new figure's when ``ax`` is None)."""
        if self.samples is None:
            raise BiolabError("familiar size: nothing to plot before calibrate()")
        if ax is None:
            from matplotlib.figure import Figure

            ax = Figure(figsize=(4.2, 3.0)).subplots()
        x, y = self.samples
        a, b = self.lit_share
        ax.scatter(x, y, s=10, color="#c62828", label="calibration views (both eyes)")
        grid = np.linspace(0, 1, 50)
        ax.plot(grid, a + b * grid, color="0.2", label=f"{a:.3f} + {b:.3f} (1 + cos φ)/2")
        ax.set_xlabel("phase (1 + cos φ)/2: share of the visible half in sunlight")
        ax.set_ylabel("lit share of the ball's disc")
        ax.set_xlim(0, 1)
        ax.set_ylim(0, max(1.0, 1.2 * float(np.percentile(y, 95))))    # a coarse retina's few outliers off the top
        ax.legend(fontsize=7, loc="upper left")
        return ax

    def _repr_png_(self) -> bytes | None:
        if self.samples is None:
            return None
        from ..viz import figure_png

        return figure_png(self.plot().figure)

    def __repr__(self) -> str:
        share = "uncalibrated" if self.lit_share is None else "lit share %.3f + %.3f (1 + cos φ)/2" % self.lit_share
        return f"FamiliarSize(radius={self.radius:g} m, {share})"
