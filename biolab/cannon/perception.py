"""What the human knows of the ball: only what its two retinas and their foveation DNNs say.

Each vision frame the two foveation networks turn the left and right ONVs into (Δθ, Δφ), the
rotation that would foveate the ball from each eye's current gaze. Three things follow:

* **Saccades and pursuit** (:meth:`Foveation.command_eyes`): each eye's position servo is sent to
  its current angles plus the network's rotation (clipped to the joint range). A far target
  makes a saccade; a moving one, re-foveated every frame, is pursued.
* **Both eyes on one ball** (:func:`yoke`): when the lines of sight do not meet and one eye's
  fovea has lost the red ball, that eye is turned onto what the other eye sees.
* **Pursuit ahead of the ball** (:func:`lead`): once the flight is known, each eye's rotation
  also carries it along the predicted flight to the next frame.
* **Where the ball is** (:func:`triangulate`): the lines of sight *through the estimated ball
  directions* (gaze plus the network's rotation) of both eyes, and the midpoint of their
  closest approach. Vergence is the only depth cue, so depth errors grow as distance² over the
  63 mm baseline (1° at 2 m is about 1 m of depth, at 0.5 m about 7 cm).
* **Where it will be** (:class:`BallTracker`): the drag-free parabola (gravity known) whose
  directions from both eyes best match all frames' lines of sight, and whose distances match the
  familiar-size cue's (:mod:`biolab.cannon.familiar_size`: the ball's known size against the solid
  angle of its image), and whose positions match the limb vision DNNs' (a limb's end effector,
  known from the body's pose, minus the discrepancy its networks see), a robust least squares
  started from the triangulated points.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import BiolabError

#: Largest gap between the two lines of sight (m) for a triangulation to count.
MAX_SKEW_M = 0.08
#: Nearest and farthest triangulated distances (m) kept.
DEPTH_RANGE_M = (0.1, 6.0)
#: A triangulation nearer than this share of the frame's familiar-size distance is taken for
#: crossed lines of sight, not the ball, and dropped (:meth:`BallTracker.add`). At the cannon's
#: 2.5 m a degree of network error moves the crossing by metres, often to a few tens of cm from
#: the face, and the start's 1/distance⁴ weights made such points outweigh the rest: on 40
#: recorded shots (seeds 1 and 5) 153 of the 1,618 triangulations with a cue were more than half
#: their distance off, 85 of them nearer than 0.4 of the cue; of the others none was, 99% lay at
#: 0.52-1.47 times the cue, whose own error is 0.92-1.13 (5th-95th percentile).
SIZE_AGREEMENT = 0.4
#: Triangulated frames the tracker needs before it predicts.
MIN_ESTIMATES = 4
#: Scale of the tracker's robust loss (deg): angular errors well beyond it count little.
ANGLE_SCALE_DEG = 1.0
#: Relative error of a familiar-size distance (:mod:`biolab.cannon.familiar_size`) that the
#: tracker weighs like an angular error of :data:`ANGLE_SCALE_DEG` (the cue's per-frame error is
#: 3-4%; weighed at its own precision it pulls the flight by the few frames where an arm hides part
#: of the ball; 6% and 20% gave slightly worse predictions on recorded shots, 3% worse still).
SIZE_SCALE = 0.1
#: The tracker's robust fit (:meth:`BallTracker._robust_fit`): at most this many steps, stopping
#: once a step lowers the cost, or moves the parabola, by less than FIT_TOL of it (scipy's
#: ``least_squares`` defaults), and the floor of its curvature, a share of the reweighting (on
#: 1,906 recorded fits: 0.1 let two jump to another basin, 0.5 took more steps).
FIT_ITERATIONS = 50
FIT_TOL = 1e-8
FIT_CURVATURE_FLOOR = 0.2
#: The fit also stops before any step when the gradient's largest element is below this (a warm
#: start already at the minimum; scipy's gtol, 1e-8, stopped a fit of a few frames 1 mm along its
#: flat valley).
FIT_GTOL = 1e-10
#: A warm-started fit that leaves more than this share of the eyes' sight lines beyond
#: :data:`ANGLE_SCALE_DEG` is fitted again from the triangulated start, the lower cost kept: the
#: Cauchy loss is flat for a parabola far from every frame, so a wrong first fit (four frames:
#: once a ball rising at 32 m/s, 4.5 m off) stays wrong while the eyes follow the ball within 1°.
RESTART_SHARE = 0.5
#: torch threads of :class:`Foveation`'s product: two, the loop shrinking Dr.Jit's pool to one
#: worker around it (:data:`biolab.cannon.loop.LOOP_DRJIT_THREADS`); beside Dr.Jit's full pool,
#: its workers spinning after the render, a second torch thread waited for a core (41 against 8 ms
#: a frame on 2 cores, an earlier stop).
STACK_THREADS = min(2, os.cpu_count() or 1)
#: Radius (deg) of the fovea whose red response tells whether an eye still has the ball.
FOVEA_DEG = 3.0
#: An eye whose foveal red is below this share of the other eye's has lost the ball (:func:`yoke`).
LOST_RED_SHARE = 0.2


class Foveation:
    """Both eyes' foveation networks, and the limb vision networks when given, run together every
    vision frame.

    Parameters
    ----------
    left, right:
        Loaded foveation models (:func:`biolab.train.load_model`: raw ONVs → (Δθ, Δφ) degrees).
    int8:
        Run them through :class:`biolab.nets.QuantizedVisionStack` (the control step's fast path,
        one int8 product per eye and front); ``False``: float32 :class:`biolab.nets.VisionStack` objects.
    limb_vision:
        A :class:`biolab.eval.LimbVision` (the limb vision DNNs of any limbs and eyes), in a stack
        of their own beside the foveation networks' (int8: one product per eye and front, as
        theirs). They must have the foveation networks' retina.
    threads:
        torch threads of the product (default :data:`STACK_THREADS`).
    """

    def __init__(self, left, right, int8: bool = True, limb_vision=None, threads: int | None = None):
        from ..nets import QuantizedVisionStack, VisionStack

        self.threads = STACK_THREADS if threads is None else max(int(threads), 1)
        self.int8 = bool(int8)
        self.limb_vision = limb_vision
        self.stack = QuantizedVisionStack([left, right], [0, 1]) if self.int8 else VisionStack([left, right])
        self.limb_stack = None
        self._executor = None
        if limb_vision is not None:
            _check_shared(left, limb_vision.models)
            # the int8 stack's inputs are the eyes its networks read (some limbs may have one eye's only)
            self._limb_eyes = sorted(set(limb_vision.inputs))
            self.limb_stack = (QuantizedVisionStack(list(limb_vision.models),
                                                    [self._limb_eyes.index(i) for i in limb_vision.inputs])
                               if self.int8 else limb_vision.stack)

    def see(self, onv: np.ndarray, defer: bool = False) -> tuple[np.ndarray, dict | "DeferredLimbs"]:
        """(2, F) raw ONVs (left, right) → the (2, 2) per-eye (Δθ, Δφ) degrees, and each limb's
        estimated discrepancy ``{limb: (3,)}`` (end effector − foveated ball, m; the mean of its
        eyes' networks; empty without limb vision networks).

        The products run on :attr:`threads` torch threads (:data:`STACK_THREADS`). ``defer``:
        the limb vision networks run in a worker thread on one torch thread, the foveation
        networks meanwhile on one more, and the discrepancies come as a :class:`DeferredLimbs`
        whose ``result()`` waits for them: the cannon loop's physics steps run while they are
        computed (:data:`biolab.cannon.loop.DEFAULTS`, ``limb_vision_lag``).
        """
        import torch

        onv = np.asarray(onv, dtype=np.float32)
        if onv.ndim != 2 or onv.shape[0] != 2:
            raise BiolabError(f"foveation expects both eyes' ONVs shaped (2, F), got {onv.shape}")
        x = torch.from_numpy(np.ascontiguousarray(onv[:, None, :]))
        threads = torch.get_num_threads()
        if defer:
            torch.set_num_threads(1)         # one core each; DeferredLimbs.result() restores the count
            limbs = DeferredLimbs(self, x, threads)
            return np.stack(_run(self.stack, x)), limbs
        torch.set_num_threads(self.threads)
        try:
            return np.stack(_run(self.stack, x)), self._limbs(x)
        finally:
            torch.set_num_threads(threads)

    def _worker(self):
        """The thread that runs the deferred limb vision networks (:class:`DeferredLimbs`), made on
        first use."""
        if self._executor is None:
            from concurrent.futures import ThreadPoolExecutor

            self._executor = ThreadPoolExecutor(1, thread_name_prefix="limb-vision")
        return self._executor

    def _limbs(self, x) -> dict:
        if self.limb_stack is None:
            return {}
        inputs = self._limb_eyes if self.int8 else list(self.limb_vision.inputs)
        return self.limb_vision.discrepancies(_run(self.limb_stack, x[inputs]))

    def __call__(self, onv: np.ndarray) -> np.ndarray:
        """(2, F) raw ONVs (left, right) → (2, 2) per-eye (Δθ, Δφ) degrees (:meth:`see`'s first part)."""
        return self.see(onv)[0]

    @staticmethod
    def command_eyes(body, delta: np.ndarray) -> np.ndarray:
        """Send each eye's servo to its current angles plus ``delta`` (2, 2) degrees, within its
        joint range; returns the commanded (2, 2) (θ, φ) degrees."""
        m, d = body.model, body.data
        out = np.empty((2, 2))
        for e, side in enumerate(("left", "right")):
            for a, angle in enumerate(("theta", "phi")):
                j = body.eye_joints[(side, angle)]
                lo, hi = m.jnt_range[j]
                goal = np.clip(d.qpos[m.jnt_qposadr[j]] + np.radians(delta[e, a]), lo, hi)
                d.ctrl[body.eye_actuators[(side, angle)]] = goal
                out[e, a] = np.degrees(goal)
        return out


def _run(stack, x) -> list[np.ndarray]:
    """A stack's outputs for one batch of ONVs, float64."""
    import torch

    with torch.no_grad():
        return [o[0].numpy().astype(float) for o in stack(x)]


class DeferredLimbs:
    """The limb vision networks' discrepancies of one vision frame, computed in a worker thread
    (:meth:`Foveation.see` with ``defer``); :meth:`result` waits for them.

    The worker runs the limb vision stack on one torch thread while the caller goes on (the
    cannon loop: the foveation networks, the tracking and ten MuJoCo steps, which leave the
    other core free; torch and MuJoCo release Python's lock while they compute). The result does
    not depend on when it is asked for.

    The worker is one thread per :class:`Foveation`, kept between frames: starting a thread for
    each frame cost the cannon loop's main thread about 4% of its time on a busy 2-core host,
    waiting for the new thread to be scheduled.
    """

    def __init__(self, foveation: Foveation, x, threads: int):
        self._threads = threads
        self._future = foveation._worker().submit(_limbs_on_one_thread, foveation, x)

    def result(self) -> dict:
        """``{limb: (3,)}``, as :meth:`Foveation.see` returns it undeferred (:meth:`close` first)."""
        self.close()
        return self._future.result()

    def close(self) -> None:
        """Wait for the worker and restore torch's thread count, which ``see`` set to one."""
        import concurrent.futures
        import torch

        concurrent.futures.wait([self._future])
        if self._threads is not None:
            torch.set_num_threads(self._threads)
            self._threads = None


def _limbs_on_one_thread(foveation: Foveation, x) -> dict:
    import torch

    # torch's (OpenMP's) thread count belongs to each thread: the worker's is set here, once
    # for all its frames, as the caller's is for its own product
    if torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    return foveation._limbs(x)


class OracleFoveation:
    """Perfect eyes: the exact (Δθ, Δφ) onto the ball in flight, read from the simulation.

    Not a perception model: the loop's diagnostic baseline. With it the interception rate
    measures the motor side alone (tracking, the rule, the teacher), so a run with the networks
    shows what perception costs. Same call as :class:`Foveation`.

    Parameters
    ----------
    body:
        The loop's :class:`biolab.body.Body` (the ball in flight is the cannon's ball with contacts).
    """

    int8 = False
    limb_vision = None

    def __init__(self, body):
        self.body = body

    def see(self, onv: np.ndarray) -> tuple[np.ndarray, dict]:
        """:meth:`Foveation.see`'s call: the exact rotations, and no limb vision."""
        return self(onv), {}

    def __call__(self, onv: np.ndarray) -> np.ndarray:
        d = self.body.data
        flying = self.body.cannon.in_flight()
        if not flying:
            return np.zeros((2, 2))
        return look_at(self.body.eyes(), d.xpos[flying[0].body])


def _check_shared(foveation, limb_models) -> None:
    """Refuse, in one line, limb vision networks that cannot run beside the foveation networks:
    another retina (the ONVs would not be theirs)."""
    from ..train import trained_retina

    def retina(m):
        r = trained_retina(m)
        return r.get("layout"), r.get("layout_params"), r.get("seed")

    for m in limb_models:
        eye, complex = m.meta.get("eye"), m.meta.get("dataset_attrs", {}).get("complex")
        if retina(m) != retina(foveation):
            raise BiolabError(f"cannon: the {eye}-eye {complex} limb vision network saw another retina "
                              f"({retina(m)}) than the foveation networks ({retina(foveation)}); synthesize its "
                              "data with the same layout and retina seed")


def sight_lines(eyes, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World origins (2, 3) and unit directions (2, 3) of both eyes' lines of sight to the ball.

    ``eyes`` are the (left, right) :class:`biolab.eye.Eye` of the body now; ``delta`` (2, 2) the
    networks' (Δθ, Δφ): the ball's direction is the gaze the eye would take after the saccade.
    """
    from ..eye import gaze_direction

    origins, directions = np.empty((2, 3)), np.empty((2, 3))
    for e, eye in enumerate(eyes):
        head = np.asarray(eye.head, dtype=float)
        origins[e] = head[:3, :3] @ np.asarray(eye.position, float) + head[:3, 3]
        directions[e] = head[:3, :3] @ gaze_direction(eye.theta + delta[e, 0], eye.phi + delta[e, 1])
    return origins, directions


def fovea_mask(eyes, radius_deg: float = FOVEA_DEG) -> np.ndarray:
    """(2, N) bool: each eye's photoreceptors within ``radius_deg`` of its fovea (retinas do not
    change during a run, so a loop computes this once)."""
    return np.stack([np.asarray(eye.retina.eccentricity_deg) < radius_deg for eye in eyes])


def red_on(onv: np.ndarray) -> np.ndarray:
    """(..., N) red-ON responses (:class:`biolab.nets.fronts.RedOn`) of (..., 3N) RGB ONVs."""
    import torch

    from ..nets.fronts import RedOn

    return RedOn()(torch.from_numpy(np.asarray(onv, dtype=np.float32))).numpy()


def foveal_red(onv: np.ndarray, fovea: np.ndarray) -> np.ndarray:
    """Each eye's red-ON response (:func:`red_on`) summed over its fovea (:func:`fovea_mask`): how
    much of the red ball the eye has on its fovea. (2,) from (2, F) RGB ONVs."""
    red = red_on(onv)
    return np.array([red[e][fovea[e]].sum() for e in range(len(fovea))], dtype=float)


def yoke(eyes, delta: np.ndarray, origins: np.ndarray, directions: np.ndarray, depth: float,
         red: np.ndarray) -> np.ndarray:
    """Both eyes' rotations when their lines of sight do not meet: a lost eye follows the other.

    A network that loses the ball sends its eye away, and from tens of degrees off it cannot find
    the ball again (its errors there are as large as the eccentricity). As Hering's law yokes the
    two eyes, an eye whose fovea sees less than :data:`LOST_RED_SHARE` of the other's red
    (:func:`foveal_red`) is taken for lost and turned onto the point the other eye sees at
    ``depth`` (the last triangulated distance); the other keeps its own rotation. What the eye
    sees decides, not what its network says: a network that sees no ball asks for a small
    rotation, so "the eye that asks for more is lost" picks the wrong one (tried: fewer balls
    intercepted).

    Parameters
    ----------
    eyes:
        The (left, right) :class:`biolab.eye.Eye` now.
    delta:
        (2, 2) the networks' (Δθ, Δφ), degrees.
    origins, directions:
        Their lines of sight (:func:`sight_lines`).
    depth:
        Distance (m) along the kept eye's line of sight.
    red:
        (2,) :func:`foveal_red` of the frame.

    Returns
    -------
    np.ndarray
        (2, 2) rotations, degrees (``delta`` itself when neither eye is lost).
    """
    kept = int(np.argmax(red))
    lost = 1 - kept
    if not red[lost] < LOST_RED_SHARE * red[kept]:
        return delta
    out = np.array(delta, dtype=float)
    out[lost] = look_at([eyes[lost]], origins[kept] + depth * directions[kept])[0]
    return out


def look_at(eyes, point: np.ndarray) -> np.ndarray:
    """(n, 2) rotations (deg) that turn each of ``eyes`` onto ``point`` (world, m), each azimuth
    the short way round: the exact saccades of :class:`OracleFoveation`, a lost eye's in :func:`yoke`."""
    out = np.empty((len(eyes), 2))
    for e, eye in enumerate(eyes):
        theta, phi = eye.angles_to(point)
        out[e] = (theta - eye.theta + 180.0) % 360.0 - 180.0, phi - eye.phi
    return out


def lead(eyes, tracker: "BallTracker", now: float, ahead: float) -> np.ndarray:
    """(2, 2) rotations (deg) that carry each eye's gaze along the tracker's predicted flight from
    ``now`` to ``now + ahead``: the velocity part of smooth pursuit, so that the eye lands where
    the ball will be when it next looks, not where it was."""
    here, there = tracker.predict([now, now + ahead])
    out = np.empty((2, 2))
    for e, eye in enumerate(eyes):
        (t0, p0), (t1, p1) = eye.angles_to(here), eye.angles_to(there)
        out[e] = (t1 - t0 + 180.0) % 360.0 - 180.0, p1 - p0
    return out


def triangulate(origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The midpoint of the closest approach of two lines of sight and their gap (m).

    Returns None when the lines are parallel, meet behind the eyes or farther than
    :data:`DEPTH_RANGE_M`, or pass farther apart than :data:`MAX_SKEW_M` (the eyes disagree on
    what they look at).
    """
    p, q = origins
    u, v = directions
    w = p - q
    b = u @ v
    denom = 1.0 - b * b
    if denom < 1e-10:
        return None
    s = (b * (v @ w) - (u @ w)) / denom
    t = ((v @ w) - b * (u @ w)) / denom
    lo, hi = DEPTH_RANGE_M
    if not (lo <= s <= hi and lo <= t <= hi):
        return None
    a, c = p + s * u, q + t * v
    gap = float(np.linalg.norm(a - c))
    if gap > MAX_SKEW_M:
        return None
    return 0.5 * (a + c), gap


def _norm(v: np.ndarray) -> float:
    """A vector's length as ``np.linalg.norm`` computes it (the root of its dot product with
    itself, the same bits) without its argument handling: the fit takes a few per step."""
    return math.sqrt(v.dot(v))


def cauchy_cost(f: np.ndarray) -> float:
    """The tracker's robust cost of residuals ``f``: ½ Σ s² log(1 + (fᵢ/s)²), s the sine of
    :data:`ANGLE_SCALE_DEG` (scipy's ``loss="cauchy"`` with that ``f_scale``)."""
    s2 = np.sin(np.radians(ANGLE_SCALE_DEG)) ** 2
    return float(0.5 * s2 * np.log1p(f * f / s2).sum())


#: Component orders of a cross product: (u × w)ᵢ = u[YZX]ᵢ w[ZXY]ᵢ − u[ZXY]ᵢ w[YZX]ᵢ.
_YZX, _ZXY = np.array([1, 2, 0]), np.array([2, 0, 1])
#: The cross-product matrices [u]×, u × v = [u]× v, as np.tensordot(u, _LEVI_CIVITA, axes=(1, 2)).
_LEVI_CIVITA = -np.array([[[0, 0, 0], [0, 0, 1], [0, -1, 0]],
                          [[0, 0, -1], [0, 0, 0], [1, 0, 0]],
                          [[0, 1, 0], [-1, 0, 0], [0, 0, 0]]], dtype=float)


class BallTracker:
    """Fits the ball's drag-free flight to both eyes' lines of sight (module docstring).

    Each frame gives two lines of sight through the networks' ball directions. Their
    triangulation is poor far away (depth error grows as distance² over the 63 mm baseline: 0.5°
    per eye is ~0.8 m at 2 m), so the flight is fitted to the *angles*, where the networks' errors
    are: the parabola ``p0 + v0 (t − t0) + ½ g (t − t0)²`` (gravity known) whose direction from
    each eye deviates least from that eye's line of sight, over all frames so far (a 6-parameter
    nonlinear least squares, robust: a Cauchy loss of scale :data:`ANGLE_SCALE_DEG`, so a frame
    where a network lost the ball counts little). Known gravity makes the flight's size
    observable from its curvature, and many frames of two eyes constrain the depth far better
    than any single triangulation. Where a frame also gives an eye's distance to the ball (the
    familiar-size cue), the log of the fitted distance over it is one more residual, an error of
    :data:`SIZE_SCALE` weighing like one of :data:`ANGLE_SCALE_DEG`: on recorded shots this
    halved the error of the predicted arrival 0.3-0.7 s ahead (docs/cannon.md). The
    weighted linear fit of the triangulated points (weights 1/distance⁴) starts it; each later
    fit starts from the previous one, and is made again from the triangulated start when it
    misses most sight lines by more than the loss's scale (:data:`RESTART_SHARE`), the lower
    cost kept.

    Parameters
    ----------
    gravity:
        World gravity (m/s²), known to the human.
    """

    def __init__(self, gravity):
        self.gravity = np.asarray(gravity, dtype=float)
        self.times: list[float] = []
        self.points: list[np.ndarray] = []
        self.weights: list[float] = []
        self.sight_times: list[float] = []
        self.origins: list[np.ndarray] = []
        self.directions: list[np.ndarray] = []
        self.distances: list[np.ndarray] = []
        self.cue_times: list[float] = []
        self.cue_points: list[np.ndarray] = []
        self.cue_scales: list[float] = []
        self._fit = None
        self._start = None
        self._cov = None
        self._constants = None

    def add(self, time: float, origins: np.ndarray, directions: np.ndarray,
            distances=None, points=None, scales=None) -> tuple[np.ndarray, float] | None:
        """Both eyes' lines of sight at ``time``: world origins and unit directions (2, 3);
        optionally each eye's distance to the ball (2,) m, NaN where an eye has none; and
        optionally ``points`` (k, 3), estimates of where the ball is now (m, world; the limb
        vision DNNs' :meth:`add_points`), each with its expected error per axis ``scales`` (k,) m.

        Returns the frame's :func:`triangulate` result (None when the eyes disagree, or when it
        lies nearer than :data:`SIZE_AGREEMENT` of an eye's familiar-size distance: crossed lines
        of sight; the frame's sight lines and distances are kept either way).
        """
        origins, directions = np.asarray(origins, float), np.asarray(directions, float)
        distances = np.full(2, np.nan) if distances is None else np.asarray(distances, float)
        if distances.shape != (2,) or np.any(distances <= 0):
            raise BiolabError(f"ball tracker: distances must be two positive numbers (m) or NaN, got {distances}")
        if points is not None:
            self.add_points(time, points, scales)
        self.sight_times.append(float(time))
        self.origins.append(origins)
        self.directions.append(directions)
        self.distances.append(distances)
        hit = triangulate(origins, directions)
        if hit is not None:
            sized = np.isfinite(distances)
            if np.any(np.linalg.norm(hit[0] - origins[sized], axis=1) < SIZE_AGREEMENT * distances[sized]):
                hit = None
        if hit is not None:
            distance = max(float(np.linalg.norm(hit[0] - origins.mean(axis=0))), 0.2)
            self.times.append(float(time))
            self.points.append(hit[0])
            self.weights.append(distance ** -4)
        self._fit = None
        return hit

    def add_points(self, time: float, points, scales) -> None:
        """Estimates of the ball's position at ``time``, ``points`` (k, 3) m, each weighed by its
        expected error per axis ``scales`` (k,) m: an error of one scale counts like a
        sight-line error of :data:`ANGLE_SCALE_DEG` (the robust loss discounts estimates far off
        the flight). The cannon loop gives here each limb's end effector minus its limb vision
        DNNs' discrepancy (:class:`biolab.eval.LimbVision`), the paper's visual estimate of where the
        ball is relative to the limb."""
        points = np.asarray(points, float).reshape(-1, 3)
        scales = np.broadcast_to(np.asarray(scales, float), (len(points),))
        if not (np.isfinite(points).all() and np.isfinite(scales).all() and (scales > 0).all()):
            raise BiolabError("ball tracker: points must be finite (k, 3) positions (m) with positive scales (k,) m")
        self.cue_times.extend([float(time)] * len(points))
        self.cue_points.extend(points)
        self.cue_scales.extend(scales.tolist())
        self._fit = None

    @property
    def ready(self) -> bool:
        return len(self.times) >= MIN_ESTIMATES

    def _triangulated_fit(self, t0: float) -> np.ndarray:
        dt = np.array(self.times) - t0
        y = np.array(self.points) - 0.5 * dt[:, None] ** 2 * self.gravity
        w = np.sqrt(np.array(self.weights) / max(self.weights))
        A = np.stack([np.ones_like(dt), dt], axis=1) * w[:, None]
        coef, *_ = np.linalg.lstsq(A, y * w[:, None], rcond=None)
        return coef.ravel()

    def _model(self, x: np.ndarray, dt: np.ndarray, o: np.ndarray, u: np.ndarray,
               log_d: np.ndarray, has_d: np.ndarray, cues) -> tuple[np.ndarray, np.ndarray]:
        """The residuals (m,) of the parabola ``x`` = (p0, v0) and their Jacobian (m, 6) d/d(p0, v0),
        in closed form, from one pass over the frames: the sines of the sight-line errors
        ``u × w / |w|`` (w each frame's and eye's vector to the ball, u its line of sight), then
        the familiar-size cue's log-distance errors, then the limb vision cues' position errors,
        each weighed as the class docstring says. The fit evaluates it a few times per frame, so
        it is written for small arrays: one (2n, 3) layout, products spelt out (numpy's
        ``cross`` and ``stack`` cost more in their axis handling than in their arithmetic)."""
        fall, lc, u_yzx, u_zxy, rows, sized, k, cue_fall, cue_jac = self._frame_constants(dt, u, has_d, cues)
        p = x[:3] + x[3:] * dt[:, None] + fall                                         # (n, 3)
        w = (p[:, None, :] - o).reshape(-1, 3)
        r = np.sqrt((w * w).sum(axis=1))[:, None]
        c = (u_yzx * w.take(_ZXY, axis=1) - u_zxy * w.take(_YZX, axis=1)) / r
        # d(u × w / |w|) / dw = [u]× / |w| − c wᵀ / |w|²; dw/dp0 = I, dw/dv0 = dt I
        wr2 = w / (r * r)
        dw = lc / r[:, :, None] - c[:, :, None] * wr2[:, None, :]
        res, jac = [c.ravel()], [np.concatenate([dw, dw * rows[:, None, None]], axis=-1).reshape(-1, 6)]
        if sized is not None:
            res.append((np.log(r[sized, 0]) - log_d) * k)
            ds = wr2[sized] * k                                                          # d log|w| / dw
            jac.append(np.concatenate([ds, ds * rows[sized, None]], axis=1))
        if cues is not None:
            cue_dt, points, weight = cues
            p = x[:3] + x[3:] * cue_dt[:, None] + cue_fall
            res.append(((p - points) * weight[:, None]).ravel())
            jac.append(cue_jac)
        return np.concatenate(res), np.concatenate(jac)

    def _frame_constants(self, dt: np.ndarray, u: np.ndarray, has_d: np.ndarray, cues) -> tuple:
        """What :meth:`_model` needs that depends on the frames alone, not on the parabola: made
        once per fit, whose few evaluations get the same arrays (they are the key, by identity;
        the fit never changes them in place): gravity's fall at each frame and cue, the lines of
        sight's cross-product matrices and their components in the orders a cross product takes
        them, each residual row's time, the sized rows and their weight, the cues' Jacobian."""
        key = (dt, u, has_d, cues)
        if self._constants is not None and all(a is b for a, b in zip(self._constants[0], key)):
            return self._constants[1]
        fall = 0.5 * self.gravity * dt[:, None] ** 2
        u = u.reshape(-1, 3)
        lc = np.tensordot(u, _LEVI_CIVITA, axes=(1, 2))
        sized = has_d.ravel() if has_d.any() else None
        k = np.sin(np.radians(ANGLE_SCALE_DEG)) / SIZE_SCALE
        cue_fall = cue_jac = None
        if cues is not None:
            cue_dt, _, weight = cues
            cue_fall = 0.5 * self.gravity * cue_dt[:, None] ** 2
            eye = weight[:, None, None] * np.eye(3)                                      # (k, 3, 3)
            cue_jac = np.concatenate([eye, eye * cue_dt[:, None, None]], axis=-1).reshape(-1, 6)
        values = fall, lc, u.take(_YZX, axis=1), u.take(_ZXY, axis=1), np.repeat(dt, 2), sized, k, cue_fall, cue_jac
        self._constants = key, values
        return values

    def _robust_fit(self, x: np.ndarray, args: tuple) -> tuple[np.ndarray | None, np.ndarray | None]:
        """The parabola minimising the Cauchy cost ½ Σ s² log(1 + zᵢ), zᵢ = (fᵢ/s)² and s the sine
        of :data:`ANGLE_SCALE_DEG`, from ``x``: Levenberg-Marquardt on the robust cost. Returns the
        parabola and its covariance, or ``(None, None)`` when the fit is not finite.

        The gradient is Jᵀ (f / (1 + z)); the curvature is the Gauss-Newton one with Triggs'
        correction for the loss, Jᵀ diag((1 − z) / (1 + z)²) J, as scipy's ``least_squares``
        scales it, but floored at :data:`FIT_CURVATURE_FLOOR` of the reweighting 1 / (1 + z): an
        outlier's negative curvature, clipped to zero, left flat directions along which a step
        could jump to another basin. A step is taken only if it lowers the cost, is no longer
        than the parabola's own size (scipy's first trust radius) and keeps the ball in front of
        both eyes at the latest frame: a sight line's sine residual is the same for a point
        behind the eye, and a fit of the first four frames once jumped there, about 5 m from the
        ball (``tests/recorded/``). Each refused step raises the damping tenfold; each accepted
        one lowers it.

        Against scipy's ``least_squares(loss="cauchy")``, the fit it replaces (1,906 fits
        recorded from the loop, both solved from the same starts; ``tests/test_cannon.py`` holds
        the two together on noisy flights): the same minimum as a tight scipy solve to 0.34 mm
        (position, and velocity over 0.5 s; median 0.0005 mm), as close as scipy's own default
        tolerances come (0.26 mm), in half of its time (1.1 against 2.2 ms a fit, idle; a median
        of 4 evaluations of residuals and Jacobian together). The covariance is scipy's
        Gauss-Newton one: the Jacobian scaled by the square root of Triggs' factor, clipped at
        machine epsilon, and the residuals' spread estimated from the cost.
        """
        s2 = np.sin(np.radians(ANGLE_SCALE_DEG)) ** 2
        eps = np.finfo(float).eps
        cost = cauchy_cost
        f, J = self._model(x, *args)
        c, damping = cost(f), 0.0
        origins, sights = args[1][-1], args[2][-1]         # the latest frame's eyes (2, 3) each
        for _ in range(FIT_ITERATIONS):
            z = f * f / s2
            weight = 1.0 / (1.0 + z)
            curvature = np.maximum((1.0 - z) * weight * weight, FIT_CURVATURE_FLOOR * weight + eps)
            hessian, gradient = (J.T * curvature) @ J, (J.T * weight) @ f
            if np.abs(gradient).max() < FIT_GTOL:
                break                    # already at the minimum (scipy's gtol): a warm start often is
            while True:
                try:
                    step = np.linalg.solve(hessian + damping * np.diag(np.diag(hessian)), -gradient)
                except np.linalg.LinAlgError:
                    step = np.full_like(x, np.nan)
                step *= min(1.0, max(_norm(x), 1.0) / max(_norm(step), eps))
                c_new = np.inf
                if np.all(((x[:3] + step[:3] - origins) * sights).sum(axis=1) > 0):
                    f_new, J_new = self._model(x + step, *args)
                    c_new = cost(f_new)
                if c_new <= c:
                    damping = damping / 10 if damping > 1e-7 else 0.0
                    break
                damping = max(10 * damping, 1e-3)
                if damping > 1e8:        # no step lowers the cost: at its minimum to precision
                    step = None
                    break
            if step is None:
                break
            done = c - c_new <= FIT_TOL * c or _norm(step) <= FIT_TOL * (FIT_TOL + _norm(x))
            x, f, J, c = x + step, f_new, J_new, c_new
            if done:
                break
        if not np.all(np.isfinite(x)):
            return None, None
        z = f * f / s2
        js = J * np.sqrt(np.maximum((1.0 - z) / (1.0 + z) ** 2, eps))[:, None]
        return x, np.linalg.pinv(js.T @ js) * (2.0 * c / max(f.size - 6, 1))

    def fit(self) -> tuple[float, np.ndarray, np.ndarray]:
        """(t0, p0, v0): position and velocity at the latest frame's time t0."""
        if not self.ready:
            raise BiolabError(f"ball tracker: {len(self.times)} estimates; it needs {MIN_ESTIMATES}")
        if self._fit is None:
            t0 = self.sight_times[-1]
            if self._start is None:
                x0 = self._triangulated_fit(t0)
            else:   # the previous fit moved to the new t0
                t_prev, p, v = self._start
                dt = t0 - t_prev
                x0 = np.concatenate([p + v * dt + 0.5 * self.gravity * dt * dt, v + self.gravity * dt])
            dt = np.array(self.sight_times) - t0
            distances = np.array(self.distances)
            has_d = np.isfinite(distances)
            cues = None if not self.cue_times else (
                np.array(self.cue_times) - t0, np.array(self.cue_points),
                np.sin(np.radians(ANGLE_SCALE_DEG)) / np.array(self.cue_scales))
            args = (dt, np.array(self.origins), np.array(self.directions), np.log(distances[has_d]), has_d, cues)
            x, self._cov = self._robust_fit(x0, args)
            if self._start is not None and (x is None or self._unexplained(x, args) > RESTART_SHARE):
                again, cov = self._robust_fit(self._triangulated_fit(t0), args)
                if again is not None and (x is None or cauchy_cost(self._model(again, *args)[0])
                                          < cauchy_cost(self._model(x, *args)[0])):
                    x, self._cov = again, cov
            if x is None:
                x, self._cov = x0, np.full((6, 6), np.inf)
            self._fit = self._start = (t0, x[:3], x[3:])
        return self._fit

    def _unexplained(self, x: np.ndarray, args: tuple) -> float:
        """The share of the eyes' sight lines (frames × 2) that the parabola ``x`` misses by more
        than :data:`ANGLE_SCALE_DEG`, from the fit's arguments ``args``."""
        dt, origins, directions, _, has_d, cues = args
        fall, _, u_yzx, u_zxy = self._frame_constants(dt, directions, has_d, cues)[:4]   # the fit's own
        w = ((x[:3] + x[3:] * dt[:, None] + fall)[:, None, :] - origins).reshape(-1, 3)
        c = u_yzx * w.take(_ZXY, axis=1) - u_zxy * w.take(_YZX, axis=1)                 # u × w
        s2 = np.sin(np.radians(ANGLE_SCALE_DEG)) ** 2
        return float(np.mean((c * c).sum(axis=1) > s2 * (w * w).sum(axis=1)))

    def spread(self, time: float) -> float:
        """The fit's standard error (m) of the predicted position at ``time``: how far to trust it."""
        t0, _, _ = self.fit()
        a = np.hstack([np.eye(3), (time - t0) * np.eye(3)])
        return float(np.sqrt(max(np.trace(a @ self._cov @ a.T), 0.0)))

    def predict(self, times) -> np.ndarray:
        """Predicted positions (n, 3) at ``times`` (s, same clock as :meth:`add`)."""
        t0, p0, v0 = self.fit()
        dt = np.asarray(times, dtype=float)[:, None] - t0
        return p0 + v0 * dt + 0.5 * self.gravity * dt ** 2
