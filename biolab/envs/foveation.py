"""Foveation as a Gymnasium task: turn both eyes onto a sphere, seeing only their ONVs.

The scene is the bundled ``foveation`` sphere, placed and sized per episode as the training
set's targets (:func:`biolab.data.targets.sample_targets`, :class:`~biolab.data.targets.TargetRanges`
defaults) except for the initial eccentricity, uniform in 0–80° as in the evaluation (the
training set puts 40% of its starts within 5° for the precision of the last saccades; a task
should not start that close that often), seen by ``biolab.Binocular()``'s two eyes at the head frame's origin (the world frame).
Each step renders both ONVs with one :class:`~biolab.render.RetinaRenderer` (one kernel, two views).

Spaces
------
observation
    ``Dict(onv_left=Box(0, inf, (F,)), onv_right=Box(0, inf, (F,)), eyes=Box(4,))``, float32:
    the two ONVs (F = 3 · photoreceptors in RGB mode: 10,800 for the paper's retina) and the
    current (θ_left, φ_left, θ_right, φ_right) in degrees (:mod:`biolab.eye` conventions).
action
    ``Box(-1, 1, (4,))``: (Δθ_left, Δφ_left, Δθ_right, Δφ_right) in units of ``max_step_deg``.
    Eye angles are clipped to |θ| ≤ ``THETA_LIMIT_DEG`` and |φ| ≤ ``PHI_LIMIT_DEG``; these
    contain every initial gaze the targets' randomisation draws (|θ| ≲ 125°, |φ| ≤ 30°) and
    every target direction.
reward
    Minus the mean over both eyes of the angle (degrees) between the gaze and the line from
    that eye to the sphere's centre (:func:`biolab.data.targets.angular_error_deg`).
    ``terminated`` when both angles are below ``tolerance_deg``; ``truncated`` after
    ``max_steps`` steps. ``info["errors_deg"]`` holds the two angles.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium
import numpy as np
from gymnasium import spaces

from ..data.synthesis import DEFAULT_LAYOUT, DEFAULT_SCENE, TARGET_ID
from ..data.targets import (EVAL_ECC_POWER, EYE_POSITIONS, TargetRanges, angular_error_deg, labels,
                             sample_targets)
from ..errors import BiolabError, check_range

#: Defaults of the environment, in one place.
DEFAULTS = {"spp": 1, "layout": DEFAULT_LAYOUT, "max_step_deg": 10.0, "tolerance_deg": 1.0, "max_steps": 20}
#: Limits of the eye angles (degrees): wide enough for every drawn initial gaze and target.
THETA_LIMIT_DEG = 150.0
PHI_LIMIT_DEG = 60.0
#: Pixels per side of each retina's response map in ``render()``.
RENDER_SIZE = 128


class FoveationEnv(gymnasium.Env):
    """Both eyes saccade onto a sphere; observations are their ONVs (module docstring).

    Parameters
    ----------
    render_mode:
        ``None`` or ``"rgb_array"`` (both retinas' response maps side by side, uint8).
    spp:
        Samples per photoreceptor, in [1, 65536].
    layout:
        Both eyes' retina layout (:func:`biolab.available_layouts`).
    max_step_deg:
        The rotation of an action component of 1, degrees, in (0, 90].
    tolerance_deg:
        Angular error below which an eye counts as foveating, degrees, in (0, 90].
    max_steps:
        Steps after which an episode is truncated, in [1, 100000].
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 4}

    def __init__(self, render_mode: str | None = None, spp: int = DEFAULTS["spp"],
                 layout: str = DEFAULTS["layout"], max_step_deg: float = DEFAULTS["max_step_deg"],
                 tolerance_deg: float = DEFAULTS["tolerance_deg"], max_steps: int = DEFAULTS["max_steps"]):
        from ..eye import Binocular
        from ..render import RetinaRenderer, SceneObjects, load_scene

        if render_mode not in (None, *self.metadata["render_modes"]):
            raise BiolabError(f"foveation env: render_mode={render_mode!r} must be None or 'rgb_array'")
        self.render_mode = render_mode
        self.spp = check_range("foveation env", "spp", spp, 1, 65536, integer=True)
        self.max_step_deg = check_range("foveation env", "max_step_deg", max_step_deg, 1e-6, 90)
        self.tolerance_deg = check_range("foveation env", "tolerance_deg", tolerance_deg, 1e-6, 90)
        self.max_steps = check_range("foveation env", "max_steps", max_steps, 1, 100000, integer=True)
        if not isinstance(layout, str):
            raise BiolabError(f"foveation env: layout={layout!r} must be a layout name (biolab.available_layouts())")
        self.ranges = replace(TargetRanges(), ecc_power=EVAL_ECC_POWER)
        self.eyes = Binocular(layout=layout)
        if not np.allclose([e.position for e in self.eyes], EYE_POSITIONS):
            raise BiolabError("foveation env: the eyes must sit where the targets' geometry puts them")
        self.eyes[0].retina  # an unknown layout fails here, in one line, before Mitsuba loads
        self.scene = load_scene(DEFAULT_SCENE)
        self.objects = SceneObjects(self.scene)
        self.renderer = RetinaRenderer(self.scene, list(self.eyes), spp=self.spp)
        features = self.renderer.retinas[0].n * (3 if self.renderer.mode == "rgb" else 1)
        onv = spaces.Box(0.0, np.inf, (features,), np.float32)
        limits = np.array([THETA_LIMIT_DEG, PHI_LIMIT_DEG] * 2, dtype=np.float32)
        self.observation_space = spaces.Dict({"onv_left": onv, "onv_right": onv,
                                              "eyes": spaces.Box(-limits, limits, (4,), np.float32)})
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self._limits = limits.astype(float).reshape(2, 2)
        self.target = self.gaze = self._onv = None
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw a new target and both eyes' initial gazes from the episode's generator.

        Returns
        -------
        (dict, dict)
            The observation and ``info`` (``errors_deg``, ``target`` centre in metres).
        """
        super().reset(seed=seed)
        draw = sample_targets(self.np_random, 1, self.ranges)
        self.target, radius = draw["target"][0], float(draw["radius"][0])
        self.objects.move(TARGET_ID, position=self.target, radius=radius)
        self.gaze = np.clip(draw["gaze"][0], -self._limits, self._limits)
        self.steps = 0
        return self._observe(), self._info(self._errors())

    def step(self, action):
        """Rotate the eyes by ``action · max_step_deg``, render, score.

        Returns
        -------
        (dict, float, bool, bool, dict)
            Observation, reward (minus the mean angular error, degrees), terminated, truncated,
            info.
        """
        if self.gaze is None:
            raise BiolabError("foveation env: call reset() before step()")
        action = np.asarray(action, dtype=float)
        if action.shape != (4,) or not np.isfinite(action).all():
            raise BiolabError(f"foveation env: action must be 4 finite numbers; got shape {action.shape}")
        delta = np.clip(action, -1.0, 1.0).reshape(2, 2) * self.max_step_deg
        self.gaze = np.clip(self.gaze + delta, -self._limits, self._limits)
        self.steps += 1
        errors = self._errors()
        terminated = bool((errors < self.tolerance_deg).all())
        truncated = not terminated and self.steps >= self.max_steps
        return self._observe(), -float(errors.mean()), terminated, truncated, self._info(errors)

    def target_angles(self) -> np.ndarray:
        """(2, 2) gaze angles (θ, φ), degrees, that foveate the target with each eye (an oracle)."""
        return self.gaze + labels(self.target[None], self.gaze[None])[0]

    def render(self):
        """Both retinas' response maps side by side, ``(RENDER_SIZE, 2 · RENDER_SIZE, 3)`` uint8."""
        if self.render_mode is None or self._onv is None:
            return None
        from ..viz import response_image

        maps = [response_image(onv, retina, size=RENDER_SIZE)
                for onv, retina in zip(self._onv, (self.renderer.retinas[i] for i in self.renderer.retina_index))]
        return (np.concatenate(maps, axis=1) * 255 + 0.5).astype(np.uint8)

    def _errors(self) -> np.ndarray:
        return angular_error_deg(self.target[None], self.gaze[None])[0]

    def _observe(self) -> dict:
        from ..eye import poses

        # The render seed comes from the episode's generator: the same reset seed, the same ONVs.
        seed = int(self.np_random.integers(0, 2**32))
        self._onv = self.renderer.render_array(poses(EYE_POSITIONS, self.gaze[:, 0], self.gaze[:, 1]), seed=seed)
        return {"onv_left": self._onv[0], "onv_right": self._onv[1],
                "eyes": self.gaze.reshape(4).astype(np.float32)}

    def _info(self, errors: np.ndarray) -> dict:
        return {"errors_deg": errors.copy(), "target": self.target.copy()}
