"""The sensorimotor loop: the cannon fires, the retinas see, the networks decide, the muscles act.

One shot (:meth:`CannonLoop.shoot`)
-----------------------------------
The body starts seated and ready, eyes ahead: the neck at its tone, both arms in the catching
posture :data:`READY_DEG` (elbows bent, hands before the chest), each limb's muscles at the
activations that hold its posture against gravity (one static optimisation per limb, made
once: a hanging arm would start every reach from the shoulder's elevation singularity, a metre
below the balls). The cannon fires shot ``k``
(:func:`biolab.cannon.shots.draw_shot`). Physics runs at MuJoCo's 2 ms step; every
``1 / vision_hz`` seconds (default 50 Hz: every 10 steps) a *vision frame*:

1. the body scene takes the simulation's poses (:class:`biolab.bridge.BodyScene`) and both
   retinas render their ONVs from it;
2. the two foveation DNNs turn the ONVs into saccades (:class:`~biolab.cannon.perception.Foveation`),
   and the limb vision DNNs, when given (``limb_vision``), in an int8 stack of their own, into
   each limb's discrepancy to the foveated ball: by default (``limb_vision_lag``) in a worker
   thread, on the core the frame's physics steps leave free, their estimates reaching the
   tracker at the next frame (a 20 ms lag, far below the ~100 ms of human visual latency);
3. the two lines of sight through the networks' ball directions, each eye's distance to the
   ball from the size of its image (:mod:`biolab.cannon.familiar_size`), and each limb's end
   effector minus its estimated discrepancy while the ball is near that limb
   (:data:`LIMB_VISION_RANGE_M`; lagged, the end effector and the time of the estimate's own
   frame), go to the ballistic tracker, which refits the flight to all
   frames, each cue weighed by its precision (:mod:`biolab.cannon.perception`);
   when their lines of sight do not meet, an eye whose fovea lost the ball is yoked to the
   other, at the ball's distance the tracker predicts for now once it is ready (before, the
   last triangulated depth, or :data:`YOKE_DEPTH_M` before any: a lost eye's line of sight
   often crosses the other's a few centimetres before the face, a depth that kept it lost);
   once the flight is sure, each eye's rotation also leads the ball to where it will be at the
   next frame (pursuit);
4. the interception rule (:mod:`biolab.cannon.intercept`) picks a limb and an aim point (at
   least :data:`~biolab.cannon.intercept.FRONT_M` in front of the eyes), once
   the tracker is sure enough of it (standard error below :data:`COMMIT_SPREAD_M`, or
   :data:`COMMIT_LATE_SPREAD_M` within :data:`COMMIT_LATEST_S` of the arrival) and the point
   is within the limb's reach (:data:`COMMIT_GAP_M`; :func:`commits`): a limb chosen on the
   first frames' guess of a far ball's depth is often the wrong one, and the choice is
   kept, but for one hand-over a shot when the prediction carries its aim point beyond its reach
   (:data:`HANDOVER_GAP_M`, :meth:`CannonLoop._hand_over`); the limb's end effector follows a
   minimum-jerk path there, timed to arrive with the ball, which is re-planned when the aim
   point moves by more than :data:`REPLAN_M`, from the path's own position, velocity and
   acceleration (a re-plan from rest would stop the hand at every new estimate). In the last
   :data:`FREEZE_S` before the arrival the interception *time* is kept and the *point* follows
   the tracker's prediction for that time: the nearer the ball, the sharper the prediction (a
   centimetre at 1 m, tens of centimetres at 2 m), and this late correction is what brings the
   aim point's median error from 4 cm to 1 cm. A plan whose time has passed by :data:`STALE_S`
   with the ball still in flight was made on a wrong fit: it is made again (:func:`frozen`).

Between frames the chosen limb's muscles get the motor teacher's activations
(:class:`biolab.control.Teacher`: inverse dynamics and static optimisation), or its voluntary
DNN's where one is given (``limbs``: the plan, ``motor_lead_s`` ahead, and the limb's state in, no
dynamics computed; once the plan has ended, plus its reflex DNN's adjustment where one is given, ``reflexes``),
every ``motor_steps`` physics steps; in between, the solved *activations* are held (the controls that
keep them are recomputed each step from the activation dynamics: holding the controls instead
would drive the activations past the solution). The neck's and the limb's static optimisations
are the loop's largest cost (41% at the last benchmark), and the loop runs BLAS on one thread
(see :meth:`CannonLoop.shoot`);
the other limbs keep their holding activations, and their networks do not run until one is
sent (a voluntary DNN asked to hold the ready posture would pull towards the posture its teacher
was trained to keep, not this one). The human never reads the ball's state: the
ONVs are its only input.

The shot ends when the ball touches anything of the body or the floor, or has flown
``flight_time + after_s`` seconds. It is **intercepted** when what it touched is the limb the
loop sent for it; a ball that drops onto a resting thigh is not (``touched`` records it).
``passive=True`` runs the same shots with no limb moving: the rate at which balls touch the
limb they were aimed at anyway, the baseline of what the loop buys.

What is measured (:class:`ShotResult`, per vision frame :class:`FrameLog`): the outcome and the
part touched; foveation error of each eye (the angle between its gaze and its true line of
sight to the ball), and its median once both eyes are within :data:`FOVEATED_DEG` of the ball;
saccade latency (launch until both eyes have turned :data:`ONSET_DEG`: a frame to see, the
network, the servo); head lag (angle between the head's forward axis and the mean
gaze); the aim point's error against the ball's true position when it got there (the eyes'
share of a miss) and the limb's distance from its planned path at the arrival (the muscles'
share); effort (mean activation of every muscle).
"""

from __future__ import annotations

import time as _time
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache
from typing import NamedTuple

import mujoco
import numpy as np
from threadpoolctl import threadpool_limits

from ..backend import drjit_threads
from ..body.cannon import BALL_CONAFFINITY, BALL_CONTYPE
from ..body.groups import LIMBS
from ..errors import BiolabError, check_range
from .familiar_size import FamiliarSize
from .intercept import plan, workspaces
from .perception import BallTracker, Foveation, OracleFoveation, fovea_mask, foveal_red, lead, sight_lines, yoke
from .shots import FLIGHT_TIME_S, Shot, draw_shot

#: Defaults of the loop, in one place. Vision at 50 Hz: at 41.7 Hz the loop ran 1.1-1.16x as fast,
#: but the eyes lost more balls (the main job 190 / 200 over two seeds, against 196 / 200; docs/cannon.md,
#: "A later stop: where the rest goes, and vision at 41.7 Hz").
DEFAULTS = dict(vision_hz=50.0, spp=1, int8=True, flight_time_s=FLIGHT_TIME_S, after_s=0.5, motor_steps=5,
                head_every=5, familiar_size=True, limb_vision_lag=True, motor_lead_s=0.05)
#: The arms' ready posture (joint angles, degrees); the legs stay seated.
READY_DEG = {"shoulder_elv_l": 35.0, "elv_angle_l": 60.0, "elbow_flexion_l": 95.0,
             "shoulder_elv_r": 35.0, "elv_angle_r": 60.0, "elbow_flexion_r": 95.0}
#: Wall-time stages of the loop (``ShotResult.stages``, seconds): MuJoCo's steps, the bridge's
#: pose sync, both retinas' render, the foveation networks, tracking and planning (with the frame
#: log), the neck's controller and the limb's teacher.
STAGES = ("physics", "bridge", "render", "vision_dnns", "tracking", "head", "motor")
#: Dr.Jit worker threads (:func:`biolab.backend.drjit_threads`) while a shot runs, but for the
#: render, which gets the process's full pool: the bridge's pose sync, the vision networks'
#: product and the physics steps run with it. After each kernel the pool's workers spin for
#: work, 10-20 ms here, about a whole vision frame: shrinking the pool ends their spin, so the
#: networks' torch threads (:data:`biolab.cannon.perception.STACK_THREADS`) get the cores (the 10
#: vision DNNs' stack right after a render: 5.5 against 11.7 ms on 2 cores), and Embree's rebuild
#: of the body's 9.8k triangles ran faster on one worker than on two. Shot by shot against the
#: full pool throughout and the stack on one thread: docs/cannon.md, "Speed". The pool is resized
#: twice a frame, around the render (four times before, around the sync and the product: 1-3% of
#: the loop's time on a busy host).
LOOP_DRJIT_THREADS = 1
#: Aim-point change (m) that re-plans the limb's path.
REPLAN_M = 0.02
#: The limb's path ends this long before the ball's predicted arrival. Zero: a path timed to
#: the arrival is the slowest, and the teacher follows it closest (30 shots with the networks:
#: 22 intercepted, against 21, 21 and 18 for paths ending 0.03, 0.05 and 0.1 s early).
ARRIVE_EARLY_S = 0.0
#: The interception time is frozen this long before the ball's predicted arrival (the point at
#: that time still follows the prediction): :func:`~biolab.cannon.intercept.plan` looks no
#: nearer than ``MIN_LEAD_S`` ahead, so it would move the aim behind the ball as it arrives.
FREEZE_S = 0.15
#: The limb is chosen once the tracker's predicted interception point is this certain (standard
#: error, m) ...
COMMIT_SPREAD_M = 0.05
#: ... or, when the ball is predicted to arrive within ``COMMIT_LATEST_S`` (the reach needs the
#: time), once it is within ``COMMIT_LATE_SPREAD_M``: an early, unsure fit often predicts an
#: arrival that is imminent only because its depth is wrong.
COMMIT_LATEST_S = 0.4
COMMIT_LATE_SPREAD_M = 0.25
#: ... and only to a point this near the limb's workspace (reach gap, m). The committed points of
#: 100 shots of the main job had gaps of 6.6 cm (median) to 16.6 cm (99th percentile); the one
#: outlier, 2.19 m, was shot 71's first plan: an early fit (standard error 0.24 m, under the
#: late limit) whose depth put the ball's crossing of the eyes' plane 0.17 s ahead, 2 m up and
#: 2.4 m away. The leg went for it, was held to that time, and missed (docs/cannon.md).
COMMIT_GAP_M = 0.3
#: A limb already sent hands the ball over to another, once a shot, when the prediction keeps its
#: aim point this far beyond its reach (reach gap, m) and the rule, free to choose again, sends
#: another limb that commits (:meth:`CannonLoop._hand_over`). No catch of the 500 shots of five
#: seeds had a flight that came farther than 17.3 cm from its limb's workspace; the three
#: largest misses there were balls aimed at a leg that an arm was sent for on an early fit,
#: whose aim drifted 0.28-0.48 m out of the arm's reach while the leg's gap fell to 4-10 cm
#: with 0.4-0.5 s to go (docs/cannon.md, "Handing the ball over").
HANDOVER_GAP_M = 0.2
#: ... for this long (s): on one frame's fit a leg just sent (seed 5's shot 12) looked 23 cm out of
#: reach, handed the ball to an arm, and the next frames put it back within the leg's reach.
HANDOVER_AFTER_S = 0.04
#: A plan whose interception time passed this long ago (s) while the ball still flies was made on
#: a wrong fit, and is made again from the tracker's prediction now (a frozen plan would keep
#: aiming at where the ball was at that past time).
STALE_S = 0.1
#: The eyes lead the ball along the tracker's prediction once it is this certain (standard
#: error, m, of the position one frame ahead). With the familiar-size cue the fit's standard error
#: shrinks sooner than its error does: at 5 cm the lead started on predictions still centimetres
#: off, and foveation 0.2-0.4 s after the launch was 1.22° (median) against 0.81° at 3 cm, the
#: interceptions the same (97 / 100).
PURSUIT_SPREAD_M = 0.03
#: The depth (m) at which a lost eye is yoked onto the other's line of sight before any frame
#: has triangulated: about the cannon's distance, where every ball starts (the eyes have seen
#: the cannon; 0.5 m off at 2.5 m is a vergence error of 0.3°, within the fovea).
YOKE_DEPTH_M = 2.5
#: Foveation error (deg) below which an eye counts as on the ball.
FOVEATED_DEG = 5.0
#: Eye rotation (deg) that marks a saccade's onset (saccade latency).
ONSET_DEG = 1.0
#: The limb's clearance from the ball is measured while its end effector is this near the ball
#: (m): farther, no part of a limb reaches it, and the distance queries would cost every step.
CLEARANCE_WITHIN_M = 0.4
#: A limb vision DNN's estimate joins the tracker only while the ball the tracker predicts for now
#: is this near that limb's end effector (m): the networks were trained on discrepancies up to
#: about this size (95th percentile of their labels, 49.7 cm), and farther they extrapolate.
LIMB_VISION_RANGE_M = 0.5


def commits(plan, spread: float, now: float) -> bool:
    """Whether the loop sends a limb for ``plan`` (a :class:`~biolab.cannon.intercept.Plan`) at
    time ``now``, given the tracker's standard error ``spread`` (m) of the ball at the plan's time:
    within :data:`COMMIT_SPREAD_M` (:data:`COMMIT_LATE_SPREAD_M` when the plan's time is less
    than :data:`COMMIT_LATEST_S` ahead), and the point within :data:`COMMIT_GAP_M` of the limb's
    reach."""
    limit = COMMIT_LATE_SPREAD_M if plan.time - now < COMMIT_LATEST_S else COMMIT_SPREAD_M
    return spread <= limit and plan.distance <= COMMIT_GAP_M


def frozen(plan, now: float) -> bool:
    """Whether ``plan``'s interception time is kept at ``now`` (its point following the prediction
    for that time): from :data:`FREEZE_S` before it until :data:`STALE_S` after, when a plan the
    ball has not met is made again."""
    return plan is not None and -STALE_S <= plan.time - now < FREEZE_S


@dataclass
class FrameLog:
    """One vision frame of a shot: time (s since launch), each eye's foveation error, gaze (θ, φ)
    and the networks' rotation (deg), head lag (deg), whether the triangulation counted, the
    chosen limb, the tracker's error and its limb vision cues' (m)."""

    shot: int
    time: float
    error_left: float
    error_right: float
    gaze_left: tuple
    gaze_right: tuple
    delta_left: tuple
    delta_right: tuple
    head_lag: float
    triangulated: bool
    limb: str
    #: The tracker's error (m) of the ball's position now, after this frame (NaN before it is ready).
    track_error: float = float("nan")
    #: Each limb vision estimate of the ball the tracker took this frame: its error (m), and its limb.
    limb_cue_errors: tuple = ()
    limb_cues: tuple = ()


@dataclass
class ShotResult:
    """The outcome of one shot (module docstring)."""

    index: int
    aim: str
    speed: float
    flight_time: float
    intercepted: bool
    touched: str
    touch_time: float
    limb: str
    plan_time: float
    aim_error: float
    closest: float
    saccade_latency: float
    foveation_error: float
    head_lag: float
    effort: float
    sim_time: float
    wall_time: float
    #: The limb's end effector's distance (m) from its planned path's point at the planned
    #: arrival (or when the shot ended, if sooner): how well the muscles executed the plan, where
    #: ``aim_error`` is how well the eyes planned it (a miss is one or the other). NaN before
    #: any plan, and in runs made before this field.
    path_error: float = float("nan")
    #: The smallest gap (m) between the ball and the chosen limb's collision geoms during the
    #: shot (MuJoCo's ``mj_geomDistance``; 0 once they touch): how near a miss came. NaN with no
    #: limb sent, or the end effector never within :data:`CLEARANCE_WITHIN_M` of the ball.
    clearance: float = float("nan")
    #: The limb first sent when it handed the ball over to ``limb`` (:data:`HANDOVER_GAP_M`), and
    #: when (s since launch); ``""`` and NaN when it kept it, and in runs made before this field.
    handed_from: str = ""
    handover_time: float = float("nan")
    stages: dict = field(default_factory=dict, repr=False)
    frames: list = field(default_factory=list, repr=False)

    def row(self) -> dict:
        """The CSV row (everything but the frames; stages as ``stage_<name>`` seconds)."""
        d = asdict(self)
        d.pop("frames")
        for name, seconds in d.pop("stages").items():
            d[f"stage_{name}"] = seconds
        return d


class CannonLoop:
    """The seated human, its eyes and networks, and the cannon: :meth:`shoot` one ball, or
    :meth:`run` many (:mod:`biolab.cannon.run`).

    Parameters
    ----------
    left, right:
        The foveation models of each eye (:func:`biolab.train.load_model`), trained on the body
        scene (``biolab synth foveation --scene body``); both None: perfect eyes
        (:class:`~biolab.cannon.perception.OracleFoveation`), the motor side's baseline.
    seed:
        The run's seed: shot ``k`` comes from ``(seed, k)``, its render seeds too.
    vision_hz:
        Vision frames per simulated second, in [10, 250] (a whole number of 2 ms steps; settable
        between shots, :attr:`vision_hz`).
    spp:
        Samples per photoreceptor of the retinas.
    int8:
        The foveation DNNs' int8 fast path (:class:`biolab.nets.QuantizedVisionStack`).
    flight_time_s:
        Flight-time range of the shots, seconds.
    after_s:
        How long a shot lasts past the ball's planned arrival before it counts as missed.
    motor_steps:
        Physics steps per motor-teacher solve, in [1, 50] (5: a 100 Hz motor loop).
    head_every:
        Physics steps per solve of the neck's controller (:class:`biolab.control.HeadController`,
        which turns the head towards the mean of both eyes' ball directions); 0: the neck holds
        its tone and the head does not turn.
    familiar_size:
        Give the tracker each eye's distance to the ball from the size of its image
        (:mod:`biolab.cannon.familiar_size`, calibrated at construction, 0.6-0.7 s); the
        networks' eyes only (perfect eyes have exact lines of sight).
    passive:
        Move no limb (the baseline; module docstring).
    neck:
        A loaded neck DNN (``biolab train motor`` on ``--complex neck`` data): a coordination DNN
        chooses the neck's activations for the head controller's demand in place of its static
        optimisation (:class:`~biolab.control.HeadController`'s ``coordination``), a voluntary DNN
        takes the place of the whole teacher (its ``voluntary``: no demand computed online);
        None: the teacher.
    limbs:
        Loaded limb voluntary DNNs (``biolab train motor --voluntary-objective`` on a limb's data),
        at most one per limb, the limb read from each model: each takes the place of its limb's
        teacher (the plan and the limb's state in, desired activations out, every
        ``motor_steps`` steps as the teacher's solve; no dynamics computed online). The limbs
        without one keep the teacher.
    reflexes:
        Loaded reflex DNNs (``reflex/model.pt`` of ``biolab train motor --voluntary-objective``), at
        most one per complex, the complex read from each model, each beside that complex's
        voluntary DNN (in ``neck`` or ``limbs``): once the complex's plan has ended, the reflex's
        adjustment, from the muscles' strains against their lengths then, is added to the voluntary
        DNN's activations, as in its training data (:class:`~biolab.control.NetworkPolicy`). A
        replanned reach starts a new plan and a new reference. The loop itself defaults to the
        teachers; ``biolab run cannon`` and the main job give it the motor networks that ship
        with the lab (:func:`~biolab.cannon.models.shipped_motor_models`) for every complex not
        given one.
    limb_vision:
        A :class:`biolab.eval.LimbVision` (limb vision DNNs of any limbs and eyes, with the
        foveation networks' retina), run in an int8 stack of their own every frame.
        Each limb's estimated discrepancy (end effector − ball, the mean of its eyes' networks)
        gives the tracker one more estimate of where the ball is, the end effector (known from
        the body's own pose) minus it, weighed by the networks' validation error, while the ball
        the tracker predicts is within :data:`LIMB_VISION_RANGE_M` of that end effector. Needs
        the networks' eyes.
    limb_vision_lag:
        Run the limb vision DNNs in a worker thread beside the frame's physics steps, their
        estimates joining the tracker one vision frame later, at their own frame's time (the
        module docstring, step 2; default True: 1.10x as fast with all 20 networks, shot by shot,
        ``benchmarks/bench_cannon_variants.py --pair lag``); False: within their own frame.
    motor_lead_s:
        How far ahead along its planned path (s) a limb's voluntary DNN is asked to be: the
        plan's position, velocity and acceleration ``motor_lead_s`` after now (the teachers get
        the plan now). The networks learnt reaches along 0.6 s paths and lag the cannon's shorter plans;
        docs/cannon.md, "Asking the limbs' networks to be ahead of their plan".
    body:
        A :class:`biolab.body.Body` to use (default: ``build_body()``).
    """

    def __init__(self, left, right, seed: int = 0, vision_hz: float = DEFAULTS["vision_hz"],
                 spp: int = DEFAULTS["spp"], int8: bool = DEFAULTS["int8"],
                 flight_time_s=DEFAULTS["flight_time_s"], after_s: float = DEFAULTS["after_s"],
                 motor_steps: int = DEFAULTS["motor_steps"], head_every: int = DEFAULTS["head_every"],
                 familiar_size: bool = DEFAULTS["familiar_size"], passive: bool = False, neck=None, limbs=(),
                 reflexes=(), limb_vision=None, limb_vision_lag: bool = DEFAULTS["limb_vision_lag"],
                 motor_lead_s: float = DEFAULTS["motor_lead_s"], body=None):
        from ..body import build_body
        from ..bridge import BodyScene
        from ..control import MotorFeatures, NetworkPolicy, Teacher
        from ..control.policy import check_motor_model
        from ..train.model_file import trained_for

        self.seed = check_range("cannon", "seed", seed, 0, 2**63 - 1, integer=True)
        self.body = body = build_body() if body is None else body
        m = body.model
        self.vision_hz = vision_hz
        self.spp = check_range("cannon", "spp", spp, 1, 1024, integer=True)
        self.flight_time_s = tuple(float(v) for v in flight_time_s)
        self.after_s = check_range("cannon", "after_s", after_s, 0, 10)
        self.motor_steps = check_range("cannon", "motor_steps", motor_steps, 1, 50, integer=True)
        self.motor_lead_s = check_range("cannon", "motor_lead_s", motor_lead_s, 0, 0.5)
        self.head_every = check_range("cannon", "head_every", head_every, 0, 50, integer=True)
        self.passive = bool(passive)
        if neck is not None:
            kind = "voluntary" if trained_for(neck)[0] == "voluntary" else "coordination"
            check_motor_model(neck, MotorFeatures.of(body, "neck"), "neck", kind)     # refused before the loop is built
            self.neck_kind = kind
        self.neck_model = neck
        reflex = {}
        for model in reflexes:
            name = trained_for(model)[1]
            if name not in (*LIMBS, "neck") or name in reflex:
                raise BiolabError(f"cannon: reflexes takes at most one reflex DNN per complex (neck, {', '.join(LIMBS)}), "
                                  f"got {'a second ' + name if name in reflex else 'a ' + str(name or '?')} model; give "
                                  "each complex's reflex/model.pt of `biolab train motor` once")
            reflex[name] = model
        if "neck" in reflex:
            if neck is None or self.neck_kind != "voluntary":
                raise BiolabError("cannon: the neck's reflex DNN adjusts the neck's voluntary DNN; give that too "
                                  "(--neck voluntary/model.pt)")
            check_motor_model(reflex["neck"], MotorFeatures.of(body, "neck"), "neck", "reflex", who="cannon: the neck's reflex")
        self.neck_reflex = reflex.get("neck")
        self.limb_models = {}       # limb → its LimbNetwork
        for model in limbs:
            name = trained_for(model)[1]
            if name not in LIMBS or name in self.limb_models:
                raise BiolabError(f"cannon: limbs takes at most one voluntary DNN per limb ({', '.join(LIMBS)}), got "
                                  f"{'a second ' + name if name in LIMBS else 'a ' + str(name or '?')} model; give "
                                  "each limb's voluntary/model.pt of `biolab train motor` once")
            features = MotorFeatures.of(body, name)
            check_motor_model(model, features, name, "voluntary", who=f"cannon: the {name}'s network")
            r = reflex.get(name)
            if r is not None:
                check_motor_model(r, features, name, "reflex", who=f"cannon: the {name}'s reflex")
            self.limb_models[name] = LimbNetwork(NetworkPolicy(model, r), features)
        alone = sorted(set(reflex) - set(self.limb_models) - {"neck"})
        if alone:
            raise BiolabError(f"cannon: the {', '.join(alone)} reflex DNN adjusts that limb's voluntary DNN; give that "
                              "too (--limb voluntary/model.pt)")
        if (left is None) != (right is None):
            raise BiolabError("cannon: give both eyes' foveation models, or neither (perfect eyes)")
        if limb_vision is not None and left is None:
            raise BiolabError("cannon: the limb vision networks run with the foveation networks (their stack); "
                              "give both eyes' foveation models, not perfect eyes")
        self.foveation = (OracleFoveation(body) if left is None
                          else Foveation(left, right, int8=int8, limb_vision=limb_vision))
        self.limb_scales = {} if limb_vision is None else limb_vision.rms_error()
        self.eye_params = eye_params(left)
        self.fovea = fovea_mask(body.eyes(**self.eye_params))
        self.tone = body.neck_tone()
        self.neck = body.group("neck").actuators
        self.workspaces = workspaces(body, seed)
        self.ready_qpos = self._ready_qpos()
        self.teachers, self.hold = {}, {}
        for name in LIMBS:
            g = body.group(name)
            teacher = Teacher(m, g.actuators, g.joints, g.end_effector_site,
                              rest=self.ready_qpos[m.jnt_qposadr[g.joints]].copy(), warm_start=True)
            self.ready()
            mujoco.mj_forward(m, body.data)
            hold = teacher.command(body.data, body.data.site_xpos[g.end_effector_site].copy()).solution.activation
            self.hold[name] = np.clip(hold, 0.0, 1.0)   # the solver's rounding reaches -1e-18
            self.teachers[name] = teacher
        self.scene = BodyScene(m, body.data, body.geom_parts)
        from ..control.head import upright_forward

        self._forward = upright_forward(body)
        self.parts = np.asarray(body.geom_parts, dtype=object)
        # what the ball can touch of each limb: its collision geoms, not the meshes drawn
        hits = (m.geom_contype & BALL_CONAFFINITY) | (m.geom_conaffinity & BALL_CONTYPE)
        self.limb_geoms = {name: np.flatnonzero((self.parts == name) & (hits > 0)) for name in LIMBS}
        self.muscles = body.muscles
        # perfect eyes have exact lines of sight: a depth cue would only add its noise
        self.size = None
        if familiar_size and left is not None:
            self.ready()
            self.size = FamiliarSize.calibrated(body, self.scene, body.eyes(**self.eye_params), self.spp,
                                                self._forward)
        self.recorder = None        # a callable(loop, shot, time) per vision frame (the video)
        self.limb_vision_lag = bool(limb_vision_lag)

    @property
    def vision_hz(self) -> float:
        """Vision frames per simulated second: the rate asked for, rounded to a whole number of
        physics steps per frame (:attr:`every`); settable between shots."""
        return 1.0 / (self.every * self.body.model.opt.timestep)

    @vision_hz.setter
    def vision_hz(self, hz: float) -> None:
        hz = check_range("cannon", "vision_hz", hz, 10, 250)
        self.every = int(round(1.0 / (hz * self.body.model.opt.timestep)))

    @property
    def config(self) -> dict:
        """What a run's results depend on (stored with them; a resumed run must match)."""
        return {"seed": self.seed, "vision_hz": self.vision_hz, "spp": self.spp, "int8": self.foveation.int8,
                "eyes": type(self.foveation).__name__,
                "flight_time_s": list(self.flight_time_s), "after_s": self.after_s,
                "motor_steps": self.motor_steps, "head_every": self.head_every, "passive": self.passive,
                "familiar_size": self.size is not None,
                # only when set: runs of the teacher's neck made before the option still resume
                **({} if self.neck_model is None else {"neck": f"{self.neck_kind} DNN"}),
                **({"limbs": {name: "voluntary DNN" for name in sorted(self.limb_models)},
                    "motor_lead_s": self.motor_lead_s} if self.limb_models else {}),
                **({"reflexes": self.reflexes} if self.reflexes else {}),
                **({"limb_vision": sorted(f"{c} ({e})" for e, c in self.foveation.limb_vision.keys),
                    "limb_vision_lag": self.limb_vision_lag}
                   if self.foveation.limb_vision is not None else {}),
                "rules": rules()}

    @property
    def reflexes(self) -> list[str]:
        """The complexes whose reflex DNN runs beside their voluntary DNN."""
        return sorted([name for name, n in self.limb_models.items() if n.policy.reflex is not None]
                      + (["neck"] if self.neck_reflex is not None else []))

    def draw(self, index: int) -> Shot:
        """Shot ``index`` of this run."""
        return draw_shot(self.body, self.seed, index, self.flight_time_s)

    def _ready_qpos(self) -> np.ndarray:
        from ..control.workspace import satisfy_joint_equalities

        body, m, d = self.body, self.body.model, self.body.data
        body.reset()
        for name, deg in READY_DEG.items():
            d.qpos[m.jnt_qposadr[m.joint(name).id]] = np.radians(deg)
        satisfy_joint_equalities(m, d)
        return d.qpos.copy()

    def ready(self) -> None:
        """The ready state: posture, neck tone, and (once computed) the limbs' holding activations."""
        body, m, d = self.body, self.body.model, self.body.data
        body.reset()
        d.qpos[:] = self.ready_qpos
        d.act[m.actuator_actadr[self.neck]] = self.tone
        d.ctrl[self.neck] = self.tone
        for name, act in getattr(self, "hold", {}).items():
            g = body.group(name).actuators
            d.act[m.actuator_actadr[g]] = act
            d.ctrl[g] = act
        mujoco.mj_forward(m, d)

    def touching(self, ball_geom: int) -> str | None:
        """The part the ball (geom id) touches now (a limb first), or None."""
        d = self.body.data
        if not d.ncon:
            return None
        pairs = d.contact.geom[:d.ncon]
        rows = np.flatnonzero((pairs == ball_geom).any(axis=1))
        if not len(rows):
            return None
        parts = [self.parts[int(g)] for g in pairs[rows].ravel() if g != ball_geom]
        return next((p for p in parts if p in LIMBS), parts[0] if parts else None)

    def shoot(self, shot: Shot | int) -> ShotResult:
        """Fire one shot and run the loop until it is intercepted or missed (module docstring)."""
        import drjit as dr

        shot = self.draw(shot) if isinstance(shot, (int, np.integer)) else shot
        body, m, d = self.body, self.body.model, self.body.data
        self.ready()
        ball = body.cannon.fire(shot.speed, direction=shot.velocity)
        f = _Flight(shot, ball, d.time, ball.position(d), BallTracker(m.opt.gravity), body.head_pose()[1, 3],
                    np.random.default_rng([self.seed, shot.index, 0xE1E5]))
        if self.head_every:
            from ..control import HeadController

            f.head = HeadController(body, every=self.head_every, **({} if self.neck_model is None
                                                                    else {self.neck_kind: self.neck_model}),
                                    **({} if self.neck_reflex is None else {"reflex": self.neck_reflex}))
        horizon = shot.flight_time + self.after_s
        wall = _time.perf_counter()
        # BLAS on one thread: the loop's matrices are small (100-200 rows), and OpenBLAS's
        # workers, spinning after each call, took the cores from Dr.Jit's render and torch:
        # every stage ran faster, the loop 0.51x -> 0.73x real time (benchmarks/bench_cannon.py);
        # Dr.Jit's workers spin too (LOOP_DRJIT_THREADS)
        f.render_threads = dr.thread_count()
        with threadpool_limits(1, user_api="blas"), drjit_threads(LOOP_DRJIT_THREADS):
            try:
                while d.time - f.t_launch < horizon:
                    if f.steps % self.every == 0:
                        self._vision_frame(f)
                    self._physics_step(f)
                    part = self.touching(ball.geom)
                    if part is not None:
                        f.touched, f.touch_time = part, d.time - f.t_launch
                        break
            finally:
                if f.limb_pending is not None:
                    f.limb_pending[0].close()    # the last frame's limb vision: nothing reads it now
        return self._result(f, _time.perf_counter() - wall)

    def _vision_frame(self, f: "_Flight") -> None:
        """Retinas → networks → eyes, tracker and plan (module docstring, steps 1-4)."""
        from ..control import MinimumJerk

        body, d, clock = self.body, self.body.data, _time.perf_counter
        t = d.time - f.t_launch
        tic = clock()
        # mj_step leaves the poses it started from: without this the retinas would see the
        # world one physics step (2 ms) before the frame's time, except right after the launch
        mujoco.mj_kinematics(body.model, d)
        eyes = body.eyes(**self.eye_params)
        self.scene.sync()
        tac = clock()
        with drjit_threads(f.render_threads):
            onv = self.scene.renderer(eyes, self.spp).render_array(seed=int(f.rng.integers(2**31)))
        toc = clock()
        lagged = self.limb_vision_lag and self.foveation.limb_vision is not None
        earlier = f.limb_pending
        if earlier is not None:             # the frame before's limb vision, run beside its physics steps
            earlier = (earlier[0].result(), *earlier[1:])
        delta, seen = self.foveation.see(onv, defer=True) if lagged else self.foveation.see(onv)
        f.stages["vision_dnns"] += clock() - toc
        f.stages["bridge"] += tac - tic
        f.stages["render"] += toc - tac
        tic = clock()
        origins, directions = sight_lines(eyes, delta)
        distances = None if self.size is None else self.size(onv, directions, delta)
        if lagged:
            f.limb_pending = (seen, t, self._effectors(), self.body.data.xpos[f.ball.body].copy())
            points, scales, cues = None, None, {}
            if earlier is not None:
                seen_then, t_then, effectors_then, ball_then = earlier
                points, scales, cues = self._limb_cues(f, t_then, seen_then, effectors_then, ball_then)
            if points is not None:          # estimates of where the ball was then: at their own time
                f.tracker.add_points(t_then, points, scales)
                points = scales = None
        else:
            points, scales, cues = self._limb_cues(f, t, seen)
        hit = f.tracker.add(t, origins, directions, distances, points, scales)
        networks = delta                  # what the networks said, for the frame log
        if hit is not None:
            f.depth = float(np.linalg.norm(hit[0] - origins.mean(axis=0)))
        else:
            if f.tracker.ready:
                depth = float(np.linalg.norm(f.tracker.predict([t])[0] - origins.mean(axis=0)))
            else:
                depth = YOKE_DEPTH_M if f.depth is None else f.depth
            delta = yoke(eyes, delta, origins, directions, depth, foveal_red(onv, self.fovea))
        if f.tracker.ready and f.tracker.spread(t + 1.0 / self.vision_hz) < PURSUIT_SPREAD_M:
            delta = delta + lead(eyes, f.tracker, t, 1.0 / self.vision_hz)
        Foveation.command_eyes(body, delta)
        if f.head is not None:
            f.head_gaze = self._head_gaze(directions)
        hold_time = frozen(f.aim, t)
        if f.tracker.ready and not self.passive:
            if hold_time:     # the time is kept, the point follows the prediction (sharpest now)
                point = f.tracker.predict([f.aim.time])[0]
                p = replace(f.aim, point=point, distance=float(self.workspaces[f.limb].gap(point[None])[0]))
            else:
                p = plan(f.tracker, t, self.workspaces, f.eyes_y, self._effectors(), keep=f.limb)
                if p is None or f.limb is None or p.distance <= HANDOVER_GAP_M:
                    f.beyond_since = np.nan
                else:
                    if np.isnan(f.beyond_since):
                        f.beyond_since = t
                    if not f.handed_from and t - f.beyond_since >= HANDOVER_AFTER_S - 1e-9:
                        p = self._hand_over(f, t, p)
            if p is not None and f.limb is None and not commits(p, f.tracker.spread(p.time), t):
                p = None              # not sure enough yet where the ball goes, or out of reach: wait
            if p is not None:
                if f.limb is None:
                    f.limb, f.plan_time = p.complex, t
                    f.desired = self.hold[f.limb]
                    start = d.site_xpos[body.group(f.limb).end_effector_site].copy(), None, None
                elif np.linalg.norm(p.point - f.path.goal) > REPLAN_M:
                    start = f.path.at(t - f.path_t0)     # on from where the path is, as fast
                else:
                    start = None
                if start is not None:
                    f.path = MinimumJerk(start[0], p.point, max(p.time - t - ARRIVE_EARLY_S, 0.1),
                                         velocity=start[1], acceleration=start[2])
                    f.path_t0, f.held = t, None
                f.aim = p
        f.frames.append(self._log(f, t, eyes, networks, hit is not None, cues))
        f.stages["tracking"] += clock() - tic
        if self.recorder is not None:
            self.recorder(self, f.shot, t, onv)

    def _hand_over(self, f: "_Flight", t: float, kept):
        """The rule's free choice at ``t`` when it sends another limb than ``f.limb`` and commits to
        it (:data:`HANDOVER_GAP_M`): the limb sent is released to its holding activations and
        ``f.limb`` cleared, so the frame sends the new one. Otherwise the ``kept`` plan."""
        free = plan(f.tracker, t, self.workspaces, f.eyes_y, self._effectors())
        if free is None or free.complex == f.limb or not commits(free, f.tracker.spread(free.time), t):
            return kept
        self.body.data.ctrl[self.body.group(f.limb).actuators] = self.hold[f.limb]
        f.handed_from, f.handover_time, f.limb = f.limb, t, None
        f.closest, f.clearance, f.path_error = np.inf, np.inf, np.nan      # measured for the new limb
        return free

    def _effectors(self) -> dict:
        """Each limb's end effector position now (world, m)."""
        d = self.body.data
        return {name: d.site_xpos[self.body.group(name).end_effector_site].copy() for name in self.workspaces}

    def _limb_cues(self, f: "_Flight", t: float, seen: dict, effectors=None, truth=None):
        """The limb vision DNNs' estimates of where the ball was at ``t`` (``seen``: each limb's
        discrepancy), those the tracker takes (the class docstring's ``limb_vision``): points
        (k, 3), their scales (k,), and ``{limb: error}`` against the ball's true position (m;
        logged, never used). ``(None, None, {})`` when there are none. ``effectors`` and
        ``truth``: the end effectors and the ball at ``t`` (default: now)."""
        if not seen or not f.tracker.ready:
            return None, None, {}
        d = self.body.data
        effectors = self._effectors() if effectors is None else effectors
        now = f.tracker.predict([t])[0]
        points, scales, names = [], [], []
        for name, discrepancy in seen.items():
            effector = effectors[name]
            if np.linalg.norm(effector - now) < LIMB_VISION_RANGE_M:
                points.append(effector - discrepancy)
                scales.append(self.limb_scales[name])
                names.append(name)
        if not points:
            return None, None, {}
        truth = d.xpos[f.ball.body] if truth is None else truth
        return np.array(points), np.array(scales), {n: round(float(np.linalg.norm(p - truth)), 4)
                                                    for n, p in zip(names, points)}

    def _head_gaze(self, directions: np.ndarray) -> np.ndarray:
        """The neck's gaze: the mean of both eyes' ball directions, clipped to the neck's range."""
        from ..control.head import PITCH_RANGE_DEG, YAW_RANGE_DEG, gaze_angles, gaze_direction

        yaw, pitch = gaze_angles(self.body, directions.sum(axis=0), self._forward)
        return gaze_direction(self.body, float(np.clip(yaw, -YAW_RANGE_DEG, YAW_RANGE_DEG)),
                              float(np.clip(pitch, -PITCH_RANGE_DEG, PITCH_RANGE_DEG)), self._forward)

    def _physics_step(self, f: "_Flight") -> None:
        """One 2 ms step: the neck's and the chosen limb's controls, then MuJoCo's step."""
        from ..control.muscles import ctrl_for_activation

        m, d, clock = self.body.model, self.body.data, _time.perf_counter
        tic = clock()
        mujoco.mj_step1(m, d)
        tac = clock()
        if f.head is None:
            d.ctrl[self.neck] = self.tone
        else:
            f.head.control(d, f.head_gaze)
        toc = clock()
        if f.limb is not None:
            muscles = self.teachers[f.limb].actuators
            if f.steps % self.motor_steps == 0:
                elapsed = d.time - f.t_launch - f.path_t0
                reference = f.path.at(elapsed)
                network = self.limb_models.get(f.limb)
                if network is not None and network.policy.reflex is not None and f.held is None \
                        and elapsed >= f.path.duration - 1e-9:
                    f.held = network.features.lengths(d)      # the plan has ended: the reflex's reference
                f.desired = (self.teachers[f.limb].command(d, *reference).solution.activation if network is None
                             else network.desired(d, f.path.at(elapsed + self.motor_lead_s), f.held))
                if elapsed <= f.path.duration:
                    site = self.body.group(f.limb).end_effector_site
                    f.path_error = float(np.linalg.norm(d.site_xpos[site] - reference[0]))
            d.ctrl[muscles] = ctrl_for_activation(m, d, muscles, f.desired)
        tuc = clock()
        mujoco.mj_step2(m, d)
        f.stages["physics"] += (tac - tic) + (clock() - tuc)
        f.stages["head"] += toc - tac
        f.stages["motor"] += tuc - toc
        f.steps += 1
        f.effort.append(float(d.act[m.actuator_actadr[self.muscles]].mean()))
        if f.limb is not None:
            site = self.body.group(f.limb).end_effector_site
            near = float(np.linalg.norm(d.site_xpos[site] - d.xpos[f.ball.body]))
            f.closest = min(f.closest, near)
            if near < CLEARANCE_WITHIN_M:
                gap = min(mujoco.mj_geomDistance(m, d, f.ball.geom, int(g), CLEARANCE_WITHIN_M, None)
                          for g in self.limb_geoms[f.limb])
                f.clearance = min(f.clearance, max(gap, 0.0))

    def _result(self, f: "_Flight", wall: float) -> ShotResult:
        m, d, shot = self.body.model, self.body.data, f.shot
        aim_error = np.nan
        if f.aim is not None:
            # where the ball truly was at the aim time: its drag-free flight from the launch as
            # MuJoCo's semi-implicit Euler steps it (velocity first), ½ g h t below the parabola
            dt, g = f.aim.time, m.opt.gravity
            true = f.launch + (shot.velocity + 0.5 * g * m.opt.timestep) * dt + 0.5 * g * dt ** 2
            aim_error = float(np.linalg.norm(f.aim.point - true))
        errors = np.array([[x.error_left, x.error_right] for x in f.frames])
        on = np.flatnonzero((errors < FOVEATED_DEG).all(axis=1))
        gaze = np.array([[*x.gaze_left, *x.gaze_right] for x in f.frames]).reshape(-1, 2, 2)
        turned = np.linalg.norm(gaze - gaze[0], axis=2)
        moved = np.flatnonzero((turned >= ONSET_DEG).all(axis=1))
        latency = float(f.frames[moved[0]].time) if len(moved) else np.nan
        after = errors[on[0]:] if len(on) else errors
        intercepted = (f.touched == shot.aim) if self.passive else (f.limb is not None and f.touched == f.limb)
        return ShotResult(
            index=shot.index, aim=shot.aim, speed=shot.speed, flight_time=shot.flight_time,
            intercepted=bool(intercepted), touched=f.touched or "nothing", touch_time=f.touch_time,
            limb=f.limb or "", plan_time=f.plan_time, aim_error=aim_error, closest=f.closest,
            saccade_latency=latency, foveation_error=float(np.median(after)),
            head_lag=float(np.mean([x.head_lag for x in f.frames])), effort=float(np.mean(f.effort)),
            sim_time=float(d.time - f.t_launch), wall_time=wall, path_error=f.path_error,
            clearance=0.0 if intercepted else (f.clearance if np.isfinite(f.clearance) else np.nan),
            handed_from=f.handed_from, handover_time=f.handover_time,
            stages=dict(f.stages), frames=f.frames)

    def _log(self, f: "_Flight", t: float, eyes, delta, triangulated: bool, cues=None) -> FrameLog:
        position = self.body.data.xpos[f.ball.body]
        track = float(np.linalg.norm(f.tracker.predict([t])[0] - position)) if f.tracker.ready else np.nan
        origins, gazes = sight_lines(eyes, np.zeros((2, 2)))     # the lines of sight now
        errors = [_angle(g, position - o) for o, g in zip(origins, gazes)]
        lag = _angle(self.body.head_pose()[:3, 2], gazes[0] + gazes[1])
        return FrameLog(f.shot.index, float(t), errors[0], errors[1],
                        (round(eyes[0].theta, 4), round(eyes[0].phi, 4)), (round(eyes[1].theta, 4), round(eyes[1].phi, 4)),
                        tuple(round(float(v), 3) for v in delta[0]),
                        tuple(round(float(v), 3) for v in delta[1]), lag, bool(triangulated), f.limb or "",
                        track, tuple((cues or {}).values()), tuple(cues or {}))


class LimbNetwork(NamedTuple):
    """A limb's voluntary DNN in the loop: the network and the features it reads."""

    policy: object      # biolab.control.NetworkPolicy
    features: object    # biolab.control.MotorFeatures of its limb

    def desired(self, data: mujoco.MjData, reference, held=None) -> np.ndarray:
        """The limb's desired activations for the plan's ``(x, v, a)`` now, within [0, 1]; with
        its reflex once ``held`` (the muscle lengths when the plan ended)."""
        return np.clip(self.policy.activations(self.features, data, reference, held), 0.0, 1.0)


@dataclass
class _Flight:
    """The state of one shot in flight (what :meth:`CannonLoop.shoot`'s steps share)."""

    shot: Shot
    ball: object
    t_launch: float
    launch: np.ndarray
    tracker: BallTracker
    eyes_y: float
    rng: np.random.Generator
    limb: str | None = None
    handed_from: str = ""
    handover_time: float = np.nan
    beyond_since: float = np.nan        # since when the limb's aim point is beyond HANDOVER_GAP_M
    depth: float | None = None
    path: object = None
    path_t0: float = 0.0
    plan_time: float = np.nan
    aim: object = None
    desired: np.ndarray | None = None
    held: np.ndarray | None = None      # the limb's muscle lengths when its plan ended (its reflex's reference)
    limb_pending: tuple | None = None   # (DeferredLimbs, time, end effectors, ball) of the frame before
    head: object = None
    head_gaze: np.ndarray | None = None
    render_threads: int = 1             # Dr.Jit's full pool, the render's (LOOP_DRJIT_THREADS)
    steps: int = 0
    touched: str = ""
    touch_time: float = np.nan
    closest: float = np.inf
    path_error: float = np.nan
    clearance: float = np.inf
    frames: list = field(default_factory=list)
    effort: list = field(default_factory=list)
    stages: dict = field(default_factory=lambda: dict.fromkeys(STAGES, 0.0))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two vectors, degrees (atan2: exact near 0)."""
    from ..control.teacher import cross3

    return float(np.degrees(np.arctan2(np.linalg.norm(cross3(a, b)), a @ b)))


#: Module constants that say how the loop runs, not what it decides: left out of :func:`rules`.
_NOT_RULES = {"STAGES", "DEFAULTS", "LOOP_DRJIT_THREADS", "STACK_THREADS"}


def rules() -> dict:
    """The constants the loop decides by (``module.NAME`` → value: the tracker's, the familiar-size
    cue's, the interception rule's and this module's thresholds), part of a run's configuration:
    a run made under other rules (an older lab, a constant changed by hand) is not resumed as
    this one's, so ``biolab demo`` shows what the lab's own code does."""
    import sys

    from . import familiar_size, intercept, perception

    out = {}
    for module in (perception, familiar_size, intercept, sys.modules[__name__]):
        name = module.__name__.rsplit(".", 1)[-1]
        for key in _own_constants(module.__name__):
            value = getattr(module, key)
            if isinstance(value, (int, float, tuple, dict)):
                out[f"{name}.{key}"] = value
    return out


@lru_cache(maxsize=None)
def _own_constants(module_name: str) -> tuple[str, ...]:
    """The upper-case names a module assigns at its top level (not those it imports), bar
    :data:`_NOT_RULES`."""
    import ast
    import inspect
    import sys

    names = set()
    for node in ast.parse(inspect.getsource(sys.modules[module_name])).body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        for target in targets:
            names.update(t.id for t in ast.walk(target) if isinstance(t, ast.Name))
    return tuple(sorted(n for n in names if n.isupper() and n not in _NOT_RULES))


def eye_params(model) -> dict:
    """The retina a foveation model was trained on (``body.eyes(**eye_params(model))``); {} for None."""
    from ..train import trained_retina

    return trained_retina(model)


def check_models(left, right) -> None:
    """Refuse foveation models trained on another scene than the body's, in one line."""
    for side, model in (("left", left), ("right", right)):
        scene = (getattr(model, "meta", None) or {}).get("dataset_attrs", {}).get("scene")
        if scene != "body":
            raise BiolabError(f"cannon: the {side} foveation model was trained on the {scene!r} scene; the "
                              "cannon needs networks trained on the body scene (biolab synth foveation --scene body)")
