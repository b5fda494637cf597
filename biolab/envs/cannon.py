"""The cannon as a Gymnasium task: see the ball with both retinas, intercept it with a limb.

Each episode is one shot of :mod:`biolab.cannon` (:func:`biolab.cannon.draw_shot`, from the
episode's generator) fired at the seated human in its ready posture (:meth:`biolab.cannon.CannonLoop.ready`:
arms before the chest, every limb holding its posture, the neck at its tone). The agent moves
the eyes and the four limbs; the head is held by the neck's tone.

Spaces
------
observation
    ``Dict`` of float32 arrays: ``onv_left``, ``onv_right`` (both retinas' ONVs of the live
    body scene, ``Box(0, inf, (10800,))``), ``eyes`` (θ, φ of the left then the right eye,
    degrees), and the limbs' proprioception in ``LIMBS`` order: ``joints`` (rad), ``velocities``
    (rad/s), ``activations`` ([0, 1]).
action
    ``Box`` of ``4 + muscles``: the eyes' rotations (Δθ, Δφ left, then right) in [-1, 1], in
    units of ``max_saccade_deg`` (each servo is sent to its angles plus the rotation, within its
    joint range), then the controls in [0, 1] of the limbs' muscles (``LIMBS`` order, each group's
    ``actuators`` order: 63 per arm, 40 per leg), held for ``frame_skip`` physics steps.
reward
    ``+1`` on the step the ball touches a limb, ``-1`` if it touches the head, neck or torso, 0 if
    it lands on the stool or the floor; any touch ends the episode (``terminated``). Every step
    costs ``effort_weight · mean(controls²)``. ``truncated`` when the shot's flight time plus
    ``after_s`` has passed untouched.
    ``info``: ``touched`` (the part, or ``""``), the shot's ``aim`` (complex), ``point`` (m) and
    ``flight_time`` (s) (:class:`~biolab.cannon.Shot`), ``ball`` (its position, m), ``effort``.
"""

from __future__ import annotations

import gymnasium
import mujoco
import numpy as np
from gymnasium import spaces

from ..body.groups import LIMBS
from ..errors import BiolabError, check_range

#: The complexes the agent drives, in the action's and the observation's order.
#: Defaults of the environment, in one place (the cannon loop's vision rate and horizon).
DEFAULTS = {"spp": 1, "frame_skip": 10, "max_saccade_deg": 30.0, "effort_weight": 0.01, "after_s": 0.5}
RENDER_SIZE = 128


class CannonEnv(gymnasium.Env):
    """Intercept the cannon's balls with the body's limbs, seeing them only through the retinas.

    Parameters
    ----------
    render_mode:
        ``None`` or ``"rgb_array"`` (both retinas' response maps side by side).
    spp:
        Samples per photoreceptor.
    frame_skip:
        Physics steps (2 ms) per environment step, in [1, 100]: 10 is the loop's 50 Hz vision.
    max_saccade_deg:
        Largest eye rotation per step, degrees.
    effort_weight:
        Weight of the mean squared muscle control in the reward.
    after_s:
        Seconds past the shot's flight time after which an episode is truncated.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, render_mode: str | None = None, spp: int = DEFAULTS["spp"],
                 frame_skip: int = DEFAULTS["frame_skip"], max_saccade_deg: float = DEFAULTS["max_saccade_deg"],
                 effort_weight: float = DEFAULTS["effort_weight"], after_s: float = DEFAULTS["after_s"]):
        from ..cannon import CannonLoop

        if render_mode not in (None, *self.metadata["render_modes"]):
            raise BiolabError(f"cannon env: render_mode={render_mode!r} must be None or 'rgb_array'")
        self.render_mode = render_mode
        self.spp = check_range("cannon env", "spp", spp, 1, 65536, integer=True)
        self.frame_skip = check_range("cannon env", "frame_skip", frame_skip, 1, 100, integer=True)
        self.max_saccade = check_range("cannon env", "max_saccade_deg", max_saccade_deg, 0, 90)
        self.effort_weight = check_range("cannon env", "effort_weight", effort_weight, 0, None)
        self.after_s = check_range("cannon env", "after_s", after_s, 0, 10)
        # the loop is the arena: the body, its ready state and holding activations, the scene
        self.arena = CannonLoop(None, None, head_every=0)
        self.body = body = self.arena.body
        m = body.model
        self.metadata = {**self.metadata, "render_fps": 1.0 / (self.frame_skip * m.opt.timestep)}
        groups = [body.group(name) for name in LIMBS]
        self.muscles = np.concatenate([g.actuators for g in groups])
        joints = np.concatenate([g.joints for g in groups])
        self._qadr, self._dofs = m.jnt_qposadr[joints], m.jnt_dofadr[joints]
        self._actadr = m.actuator_actadr[self.muscles]
        self.renderer = self.arena.scene.renderer(body.eyes(), spp=self.spp)
        features = self.renderer.retinas[0].n * (3 if self.renderer.mode == "rgb" else 1)
        free = lambda size: spaces.Box(-np.inf, np.inf, (size,), np.float32)  # noqa: E731
        self.observation_space = spaces.Dict({
            "onv_left": spaces.Box(0.0, np.inf, (features,), np.float32),
            "onv_right": spaces.Box(0.0, np.inf, (features,), np.float32),
            "eyes": free(4), "joints": free(len(joints)), "velocities": free(len(joints)),
            "activations": spaces.Box(0.0, 1.0, (len(self.muscles),), np.float32)})
        low = np.r_[np.full(4, -1.0), np.zeros(len(self.muscles))].astype(np.float32)
        high = np.ones(4 + len(self.muscles), dtype=np.float32)
        self.action_space = spaces.Box(low, high, dtype=np.float32)
        self.shot = self.ball = None
        self._onv = None

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Draw a shot from the episode's generator, put the body in its ready state, fire."""
        from ..cannon import draw_shot

        super().reset(seed=seed)
        self.shot = draw_shot(self.body, int(self.np_random.integers(0, 2**31)), 0, self.arena.flight_time_s)
        self.arena.ready()
        self.ball = self.body.cannon.fire(self.shot.speed, direction=self.shot.velocity)
        self.t0 = self.body.data.time
        return self._observe(), self._info("", 0.0)

    def step(self, action):
        """Rotate the eyes, hold the muscle controls for ``frame_skip`` steps, observe, score."""
        from ..cannon.perception import Foveation

        if self.shot is None:
            raise BiolabError("cannon env: call reset() before step()")
        action = np.asarray(action, dtype=float)
        if action.shape != self.action_space.shape or not np.isfinite(action).all():
            raise BiolabError(f"cannon env: action must be {self.action_space.shape[0]} finite numbers "
                              f"(4 eye rotations, then {len(self.muscles)} muscle controls); got shape {action.shape}")
        action = np.clip(action, self.action_space.low, self.action_space.high)
        m, d = self.body.model, self.body.data
        Foveation.command_eyes(self.body, self.max_saccade * action[:4].reshape(2, 2))
        d.ctrl[self.muscles] = action[4:]
        touched = None
        for _ in range(self.frame_skip):
            d.ctrl[self.arena.neck] = self.arena.tone
            mujoco.mj_step(m, d)
            touched = self.arena.touching(self.ball.geom)
            if touched is not None:
                break
        mujoco.mj_forward(m, d)
        if not np.isfinite(d.qpos).all():
            raise BiolabError("cannon env: the simulation diverged; reset the environment")
        effort = float(np.mean(action[4:] ** 2))
        reward = -self.effort_weight * effort
        if touched in LIMBS:
            reward += 1.0
        elif touched in ("head", "neck", "torso"):
            reward -= 1.0
        terminated = touched is not None
        truncated = not terminated and d.time - self.t0 >= self.shot.flight_time + self.after_s
        return self._observe(), reward, terminated, truncated, self._info(touched or "", effort)

    def render(self):
        """Both retinas' response maps side by side, ``(RENDER_SIZE, 2 · RENDER_SIZE, 3)`` uint8."""
        if self.render_mode is None or self.shot is None:
            return None
        from ..viz import response_image

        retinas = [self.renderer.retinas[i] for i in self.renderer.retina_index]
        maps = [response_image(o, r, size=RENDER_SIZE) for o, r in zip(self._onv, retinas)]
        return (np.concatenate(maps, axis=1) * 255 + 0.5).astype(np.uint8)

    def _observe(self) -> dict:
        body, d = self.body, self.body.data
        self.arena.scene.sync()
        eyes = body.eyes()
        poses = np.stack([e.to_world() for e in eyes])
        # the render seed from the episode's generator: the same reset seed, the same ONVs
        self._onv = self.renderer.render_array(poses, seed=int(self.np_random.integers(0, 2**32)))
        obs = {"onv_left": self._onv[0], "onv_right": self._onv[1],
               "eyes": [eyes[0].theta, eyes[0].phi, eyes[1].theta, eyes[1].phi],
               "joints": d.qpos[self._qadr], "velocities": d.qvel[self._dofs],
               # the static optimisation's activations carry rounding below 0 (1e-18)
               "activations": np.clip(d.act[self._actadr], 0.0, 1.0)}
        return {k: np.asarray(v, dtype=np.float32).copy() for k, v in obs.items()}

    def _info(self, touched: str, effort: float) -> dict:
        s = self.shot
        return {"touched": touched, "aim": s.aim, "point": s.point.copy(), "flight_time": s.flight_time,
                "ball": self.ball.position(self.body.data), "effort": effort}
