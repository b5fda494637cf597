"""Reaching as a Gymnasium task: drive a hand (or a foot) to a red sphere with the complex's muscles.

The seated body (:func:`biolab.body.build_body`) in MuJoCo, the target sphere shown in its scene
and both eyes turned to it (:func:`biolab.reaching.start_reach`); each episode draws a reachable
target and start posture as :func:`biolab.control.reach_trials` does
(:func:`biolab.reaching.draw_reach`, from the episode's generator). The neck holds its tone; the
other complexes get no control.

Spaces
------
observation
    ``Dict`` of float32 arrays:

    - ``onv_left``, ``onv_right`` (with ``onv=True``): both retinas' ONVs of the live body scene
      (:class:`biolab.bridge.BodyScene`, the paper's 3,600-photoreceptor retinas: ``Box(0, inf, (10800,))``);
    - proprioception of the complex: ``joints`` (its joint angles, rad), ``velocities``
      (rad/s), ``activations`` (its muscles' activations, [0, 1]), ``muscle_lengths`` (m) and
      ``muscle_velocities`` (m/s) of their tendons;
    - ``discrepancy`` (with ``discrepancy=True``): end effector minus target (m, world), what the
      paper's limb vision DNNs estimate from the ONVs: privileged information for agents without vision.
action
    ``Box(0, 1, (muscles,))``: the controls of the complex's muscles, in
    ``body.group(group).actuators`` order, held for ``frame_skip`` physics steps (2 ms each).
reward
    ``-(distance + effort_weight · mean(action²))``, distance in metres from the end effector to the
    target's centre. Never ``terminated`` (holding the target is part of the task); ``truncated``
    after ``max_steps``. ``info``: ``distance`` (m), ``effort``, ``solved`` (distance < ``tolerance``),
    ``target`` (m).
"""

from __future__ import annotations

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from ..errors import BiolabError, check_range

#: Defaults of the environment, in one place: 10 physics steps (20 ms, a 50 Hz vision rate) per
#: environment step, 50 steps (1 s, the teacher's reach and settle time) per episode.
DEFAULTS = {"group": "left_arm", "onv": True, "discrepancy": False, "spp": 1, "frame_skip": 10,
            "max_steps": 50, "effort_weight": 0.1, "tolerance": 0.02}
#: Pixels per side of each retina's response map in ``render()``.
RENDER_SIZE = 128


class ReachingEnv(gymnasium.Env):
    """A complex's end effector to a visible target by its muscles (module docstring).

    Parameters
    ----------
    group:
        ``left_arm``, ``right_arm`` (reaching) or ``left_leg``, ``right_leg`` (kicking).
    render_mode:
        ``None`` or ``"rgb_array"`` (both retinas' response maps side by side, uint8).
    onv:
        Observe both retinas' ONVs (rendered from the live scene every step, about 25 ms on
        the 2-core machine); ``False`` leaves them out, for fast agents given ``discrepancy``.
    discrepancy:
        Observe the end effector minus the target (m). Without ONVs the target must be observed
        this way.
    spp:
        Samples per photoreceptor, in [1, 65536].
    frame_skip:
        Physics steps per environment step, in [1, 1000].
    max_steps:
        Steps after which an episode is truncated, in [1, 100000].
    effort_weight:
        Weight of the mean squared control in the reward, ≥ 0.
    tolerance:
        Distance (m) below which ``info["solved"]`` is true.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, group: str = DEFAULTS["group"], render_mode: str | None = None,
                 onv: bool = DEFAULTS["onv"], discrepancy: bool = DEFAULTS["discrepancy"],
                 spp: int = DEFAULTS["spp"], frame_skip: int = DEFAULTS["frame_skip"],
                 max_steps: int = DEFAULTS["max_steps"], effort_weight: float = DEFAULTS["effort_weight"],
                 tolerance: float = DEFAULTS["tolerance"]):
        from ..body import build_body
        from ..body.groups import check_limb

        if render_mode not in (None, *self.metadata["render_modes"]):
            raise BiolabError(f"reaching env: render_mode={render_mode!r} must be None or 'rgb_array'")
        self.group = check_limb(group, "reaching task")
        self.onv, self.discrepancy = bool(onv), bool(discrepancy)
        if not (self.onv or self.discrepancy):
            raise BiolabError("reaching env: with onv=False nothing shows the target; set discrepancy=True")
        self.render_mode = render_mode
        self.spp = check_range("reaching env", "spp", spp, 1, 65536, integer=True)
        self.frame_skip = check_range("reaching env", "frame_skip", frame_skip, 1, 1000, integer=True)
        self.max_steps = check_range("reaching env", "max_steps", max_steps, 1, 100000, integer=True)
        self.effort_weight = check_range("reaching env", "effort_weight", effort_weight, 0, None)
        self.tolerance = check_range("reaching env", "tolerance", tolerance, 0, None)
        self.body = build_body()
        m = self.body.model
        self.complex = self.body.group(self.group)
        self.neck = self.body.group("neck").actuators
        self.tone = self.body.neck_tone()
        self.metadata = {**self.metadata, "render_fps": 1.0 / (self.frame_skip * m.opt.timestep)}
        self.scene = self.renderer = None
        if self.onv or render_mode:
            from ..bridge import BodyScene

            self.scene = BodyScene(m, self.body.data, self.body.geom_parts)
            self.renderer = self.scene.renderer(self.body.eyes(), spp=self.spp)
        g = self.complex
        dofs = m.jnt_dofadr[g.joints]
        self._qadr, self._dofs = m.jnt_qposadr[g.joints], dofs
        self._actadr = m.actuator_actadr[g.actuators]
        n, j = len(g.actuators), len(g.joints)
        free = lambda size: spaces.Box(-np.inf, np.inf, (size,), np.float32)  # noqa: E731
        obs = {"joints": free(j), "velocities": free(j), "activations": spaces.Box(0.0, 1.0, (n,), np.float32),
               "muscle_lengths": free(n), "muscle_velocities": free(n)}
        if self.onv:
            features = self.renderer.retinas[0].n * (3 if self.renderer.mode == "rgb" else 1)
            obs["onv_left"] = obs["onv_right"] = spaces.Box(0.0, np.inf, (features,), np.float32)
        if self.discrepancy:
            obs["discrepancy"] = free(3)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Box(0.0, 1.0, (n,), np.float32)
        self.reach = None
        self._onv = None
        self.steps = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw a target and a start posture from the episode's generator; the body at rest there.

        Returns
        -------
        (dict, dict)
            The observation and ``info``.
        """
        from ..reaching.episode import draw_reach, start_reach

        super().reset(seed=seed)
        self.reach = draw_reach(self.body, self.group, self.np_random)
        start_reach(self.body, self.reach, visible=True, tone=self.tone)
        self.steps = 0
        return self._observe(), self._info(0.0)

    def step(self, action):
        """Hold ``action`` as the complex's controls for ``frame_skip`` physics steps, observe, score.

        Returns
        -------
        (dict, float, bool, bool, dict)
            Observation, reward, terminated (always False), truncated, info.
        """
        if self.reach is None:
            raise BiolabError("reaching env: call reset() before step()")
        action = np.asarray(action, dtype=float)
        if action.shape != self.action_space.shape or not np.isfinite(action).all():
            raise BiolabError(f"reaching env: action must be {self.action_space.shape[0]} finite controls in "
                              f"[0, 1]; got shape {action.shape}")
        m, d = self.body.model, self.body.data
        action = np.clip(action, 0.0, 1.0)
        d.ctrl[self.neck] = self.tone  # the other muscles stay at 0, the eyes' servos where reset put them
        d.ctrl[self.complex.actuators] = action
        for _ in range(self.frame_skip):
            mujoco.mj_step(m, d)
        mujoco.mj_forward(m, d)  # positions of the state reached (mj_step leaves those it started from)
        if not np.isfinite(d.qpos).all():
            raise BiolabError("reaching env: the simulation diverged; reset the environment")
        self.steps += 1
        effort = float(np.mean(action ** 2))
        distance = self.distance()
        truncated = self.steps >= self.max_steps
        return (self._observe(), -(distance + self.effort_weight * effort), False, truncated,
                self._info(effort))

    def distance(self) -> float:
        """Distance from the end effector to the target's centre, metres."""
        return float(np.linalg.norm(self._effector() - self.reach.target))

    def render(self):
        """Both retinas' response maps side by side, ``(RENDER_SIZE, 2 · RENDER_SIZE, 3)`` uint8."""
        if self.render_mode is None or self.reach is None:
            return None
        from ..viz import response_image

        onv = self._onv if self._onv is not None else self._render_onv()
        retinas = [self.renderer.retinas[i] for i in self.renderer.retina_index]
        maps = [response_image(o, retina, size=RENDER_SIZE) for o, retina in zip(onv, retinas)]
        return (np.concatenate(maps, axis=1) * 255 + 0.5).astype(np.uint8)

    def _effector(self) -> np.ndarray:
        return self.body.data.site_xpos[self.complex.end_effector_site]

    def _render_onv(self) -> np.ndarray:
        """(2, F) ONVs of the eyes' current poses (the renderer's fast path: no chief rays)."""
        self.scene.sync()
        poses = np.stack([e.to_world() for e in self.body.eyes()])
        # The render seed comes from the episode's generator: the same reset seed, the same ONVs.
        return self.renderer.render_array(poses, seed=int(self.np_random.integers(0, 2**32)))

    def _observe(self) -> dict:
        m, d = self.body.model, self.body.data
        acts = self.complex.actuators
        obs = {"joints": d.qpos[self._qadr], "velocities": d.qvel[self._dofs], "activations": d.act[self._actadr],
               "muscle_lengths": d.actuator_length[acts], "muscle_velocities": d.actuator_velocity[acts]}
        self._onv = None
        if self.onv:
            self._onv = self._render_onv()
            obs["onv_left"], obs["onv_right"] = self._onv[0], self._onv[1]
        if self.discrepancy:
            obs["discrepancy"] = self._effector() - self.reach.target
        return {k: np.asarray(v, dtype=np.float32).copy() for k, v in obs.items()}

    def _info(self, effort: float) -> dict:
        distance = self.distance()
        return {"distance": distance, "effort": effort, "solved": distance < self.tolerance,
                "target": self.reach.target.copy()}
