"""Training a complex's motor DNNs: the ``biolab.motor/5`` reader and :func:`fit_motor`.

A row of the store is a trial; it gives one training sample per control step. The chunk grid,
the seeded validation split (whole trials: validation reaches are never trained on) and the
streaming of :class:`~biolab.train.dataset.ChunkStream` are the vision datasets'.

The label is the teacher's desired activation (``desired``: its static optimisation without the
one-step bounds of activation dynamics; :mod:`biolab.control.features` says why). The voluntary
DNN's input is the stored voluntary state without its last M values, the current activations.

- ``part="voluntary"``: voluntary inputs → desired activations, every step of the trial.
  With ``objective=True`` it is not fitted to the labels but trained as the coordination DNN is
  (below: the static optimisation's log objective at the steps that recorded its problem, outputs
  in (0, 1)), from its own inputs: the demand is computed from the plan and the state by the task
  law, so a network that sees both can learn to meet it without being given it. Imitating the
  labels (behaviour cloning) weighs every muscle alike; the objective weighs an activation error
  by the torque it costs. The network then inherits the task law the data's problems were posed
  at (``biolab synth motor --problem-omega``): the coordination DNN's laws, 40/s on the neck and
  20/s on the limbs. After one DAgger round it meets the neck's, the hand's and the foot's bars
  (docs/motor_networks.md); behaviour cloning met neither the neck's nor the hand's.
- ``part="reflex"``: reflex inputs → desired activations during the hold (steps from
  ``hold_step`` on). With a ``base_model`` (the trained voluntary DNN) the label is the teacher's activation
  minus the voluntary DNN's prediction: the reflex learns what the voluntary DNN leaves undone,
  so their sum, which the controller applies, imitates the teacher without counting a
  correction twice. With ``objective=True`` (and a voluntary DNN trained on the objective as
  ``base_model``) the reflex is trained as that voluntary DNN is: at the hold's steps that recorded
  the static optimisation's problem, the loss is the same log objective of the activations the
  controller applies, ``clip(voluntary + reflex, 0, 1)``, the voluntary DNN frozen. The labels'
  residual only sets the output scaling (its spread about zero). The reflex starts from no
  adjustment (its output layer at zero, ``ChunkedData.zero_output``) and the training keeps that
  start as its epoch 0, so the reflex it returns never scores worse on the validation hold than
  its voluntary DNN alone. Why the objective: a voluntary DNN trained on the objective does not
  imitate the labels (it spends about 80% of the teacher's effort), so the labels' residual is
  the difference between two solutions, not an error to correct. A reflex fitted to it made the
  right arm's reaches worse: 5.7 cm against 1.8 cm without it (docs/motor_networks.md). On the
  objective the reflex can only lower the cost of the problems the hold poses, from what the
  strains and strain rates tell it.
- ``part="coordination"``: the coordination DNN, ``(q, q̇, τ)`` → activations in (0, 1)
  (:mod:`biolab.control.features`), at the steps that recorded the static optimisation's problem
  (``factor``). It is not fitted to the labels but trained on the optimisation's own objective
  (:meth:`MotorData.objective`), self-supervised: ``min_{μ ≥ 0} ‖C a − d + B μ‖² + w ‖a − a_rest‖²``,
  with ``(C, d, B)`` the step's ``Demand.residual_factor`` (``μ``: the forces of the joint limits
  the step presses, one-sided) and ``w``, ``a_rest`` the teacher's effort weight and
  tone, each sample's divided by its value at the tone ``a = a_rest``. That division changes no
  sample's minimiser, only how samples trade off: unscaled, the reach's large torques (mean
  objective five times the hold's on the left arm) dominate the loss; divided, the same
  network's reaches ended 6.2 cm off instead of 10.3 (median, 20 targets; 95th percentile 9.8
  against 24.0; prototype, 496 trials, 16,000 steps), and with ``biolab train motor`` on 512
  trials 9.2 instead of 9.5 (95th percentile 19.4 against 25.3; docs/motor_networks.md). Why not the labels: imitating them
  (behaviour cloning) weighs every muscle alike, while the residual weighs an activation error by the torque it costs, in the kinetic metric,
  with the constraint forces eliminated and the joint limits able to push, not pull
  (:func:`limit_forces`); many activation patterns give nearly
  the same torque and the objective does not insist on the teacher's. Measured on the left
  arm (docs/motor_networks.md), the reaches a coordination DNN drives end about a third as far
  off as behaviour cloning's (7.2 against 19.9 cm, trained with a cosine step size), not yet
  within the bar. Its validation figure is the mean
  relative objective (the tone scores 1), not an MSE.
  Option ``task_weight`` ``β`` adds ``β ‖H s‖²``, the residual the effector feels
  (``Demand.task_factor``): the teacher leaves almost none there, a network trained on the
  kinetic metric alone leaves much (docs/motor_networks.md).
  Option ``loss`` ``"log"`` (the default) trains on the logarithm of each sample's relative
  objective. No step's minimiser changes, but each step's gradient is divided by its current
  objective: halving a step's objective gains as much on a small demand as on a large one. On
  the relative objective itself a step that needs little torque counts for little however far
  the network is from that step's optimum (its validation steps' median residual was 34 times
  the teacher's optimum while the mean was within 1.3), and its reaches ended farther off
  (docs/motor_networks.md). The validation figure is then the geometric mean of the relative
  objective.
- ``part="coordination"`` with option ``paced``: the *paced* coordination DNN. Its inputs end with the
  current activations and its outputs lie within what activation dynamics reach from them in
  one time step (:func:`~biolab.nets.step_reach`, the output layer of a paced
  :class:`~biolab.nets.ScaledNet`): the same objective, minimised within the same bounds as the
  teacher's own static optimisation, whose bounded activations (``act + delta``) are then its
  labels' optimum. The unpaced DNN gives the optimum without those bounds, which the controller
  approaches as fast as activation dynamics allow; on the arm its commanded activations changed
  twice as much from step to step as the labels'. Measured, the paced network does worse
  (docs/motor_networks.md): its one-step choices compound.
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path

import numpy as np

from ..errors import BiolabError
from ..nets.motor import REFLEX_HIDDEN, VOLUNTARY_HIDDEN
from .config import COORDINATION_DEFAULTS, COORDINATION_LOSSES
from .dataset import ChunkedData

FORMAT = "biolab.motor/5"
#: Coordinate-descent sweeps of :func:`limit_forces` (on a leg's steps 4 already give NNLS's optimum but on 0.2%).
LIMIT_SWEEPS = 6
PARTS = ("voluntary", "reflex", "coordination")
#: The paced coordination DNN's training samples whose current activations are redrawn
#: (:meth:`MotorData.perturb`), and the spread of the redraw (activation).
PACED_PERTURB_SHARE = 0.5
PACED_PERTURB_SPREAD = 0.25


def coordination_options(part: str, options: dict | None) -> dict | None:
    """``options`` completed with :data:`COORDINATION_DEFAULTS` and checked, for the
    coordination DNN; ``None`` for the other parts (which take none)."""
    if part != "coordination":
        if options:
            raise BiolabError(f"only the coordination DNN takes coordination options ({', '.join(options)}), "
                              f"not the {part} DNN")
        return None
    options = {**COORDINATION_DEFAULTS, **(options or {})}
    unknown = set(options) - set(COORDINATION_DEFAULTS)
    if unknown:
        raise BiolabError(f"unknown coordination option(s) {', '.join(sorted(unknown))}; "
                          f"allowed: {', '.join(COORDINATION_DEFAULTS)}")
    weight = float(options["task_weight"])
    if not weight >= 0:
        raise BiolabError(f"task_weight {options['task_weight']!r} must be >= 0 (0: the static optimisation's own objective)")
    if options["loss"] not in COORDINATION_LOSSES:
        raise BiolabError(f"loss {options['loss']!r} is not one of {', '.join(COORDINATION_LOSSES)}")
    return {"paced": bool(options["paced"]), "task_weight": weight, "loss": options["loss"]}


class MotorData(ChunkedData):
    """An opened motor dataset, read by chunk for one of its two networks.

    Parameters
    ----------
    path
        The dataset directory (``biolab synth motor``).
    part
        ``"voluntary"``, ``"reflex"`` or ``"coordination"``.
    base_model
        For the reflex: a voluntary model (loaded, or a model file) whose predictions are
        subtracted from the labels (module docstring).
    options
        For the coordination DNN, :func:`coordination_options`: ``paced`` (module docstring:
        inputs that end with the current activations, the teacher's bounded activations as
        labels), ``task_weight`` and ``loss``.
    objective
        For the voluntary DNN, or for the reflex with its ``base_model``: train it on the static
        optimisation's log objective instead of the labels (module docstring).
    """

    units = "activation"
    log_loss = False

    def __init__(self, path, part: str = "voluntary", base_model=None, options: dict | None = None,
                 objective: bool = False):
        import zarr

        self.path = Path(path)
        if part not in PARTS:
            raise BiolabError(f"motor network {part!r} is not one of {', '.join(PARTS)}")
        try:
            group = zarr.open_group(str(self.path), mode="r")
            attrs = dict(group.attrs)
        except Exception as e:
            raise BiolabError(f"{self.path} is not a zarr dataset ({type(e).__name__}); make one with "
                              "`biolab synth motor --complex left_arm --n N -o DIR`") from None
        if attrs.get("format") != FORMAT:
            raise BiolabError(f"{self.path} has format {attrs.get('format')!r}, expected {FORMAT!r}; make one with "
                              "`biolab synth motor --complex left_arm --n N -o DIR`")
        self.attrs, self.eye, self.part = attrs, part, part
        self.group = group
        f = attrs["features"]
        self.n, self.chunk = int(attrs["n"]), int(attrs["chunk"])
        if self.n < 2:
            raise BiolabError(f"{self.path}: {self.n} complete trials; training needs at least two")
        self.first_step = int(f["hold_step"]) if part == "reflex" else 0
        self.samples_per_row = int(f["steps"]) - self.first_step
        self.num_outputs = int(f["muscles"])
        self.options = coordination_options(part, options)
        self.paced = bool(self.options and self.options["paced"])
        if objective and part == "coordination":
            raise BiolabError("objective=True trains the voluntary or the reflex DNN on the static optimisation's "
                              "objective; the coordination DNN is always trained on it")
        if objective and part == "reflex" and base_model is None:
            raise BiolabError("a reflex trained on the objective adjusts a voluntary DNN's activations: give the "
                              "voluntary model (base_model) it was trained on the objective with")
        self.on_objective = part == "coordination" or bool(objective)
        self.first_problem = 0      # the first recorded problem read (the hold's, for the reflex)
        if self.on_objective:
            self.task_weight = self.options["task_weight"] if self.options else 0.0
            self.log_loss = self.options["loss"] == "log" if self.options else True
            self.every, self.samples_per_row = int(f["factor_every"]), int(f["factor_steps"])
            if part == "reflex":
                self.first_problem = -(-self.first_step // self.every)
                self.samples_per_row -= self.first_problem
            self.effort_weight, self.rest = float(attrs["teacher_effort_weight"]), float(attrs["teacher_tone"])
        if part == "coordination":
            self.num_features = 3 * int(f["dofs"]) + (self.num_outputs if self.paced else 0)
        else:
            self.num_features = int(f[part]) - (self.num_outputs if part == "voluntary" else 0)
        # the reflex's output is an adjustment: it is not bounded, the activations it adjusts are
        self.bounded = self.on_objective and part != "reflex"
        # On the objective a reflex starts from no adjustment, its voluntary DNN's own score: from
        # He-normal weights the legs' reflexes never got below doing nothing in 10 epochs
        # (validation hold objective 1.6-2.7% above their voluntary DNN's).
        self.zero_output = part == "reflex" and self.on_objective
        self.objective = self._objective if self.on_objective else None
        self.outputs = tuple(f"a_{m}" for m in attrs.get("muscles", range(self.num_outputs)))
        self.default_hidden = REFLEX_HIDDEN if part == "reflex" else VOLUNTARY_HIDDEN
        if base_model is not None and part != "reflex":
            raise BiolabError("a base model only applies to the reflex network (it learns the voluntary's residual)")
        if isinstance(base_model, (str, Path)):
            from .model_file import load_model

            base_model = load_model(base_model)
        self.base_model = base_model

    @property
    def title(self) -> str:
        on = " (objective)" if self.on_objective and self.part != "coordination" else ""
        return f"{self.attrs['complex']} {'paced ' if self.paced else ''}{self.part}{on}"

    @cached_property
    def pace(self) -> dict | None:
        """A paced coordination DNN's activation dynamics (:class:`~biolab.nets.ScaledNet`'s
        ``pace``), read from the body the dataset was made with; ``None`` unpaced."""
        if not self.paced:
            return None
        from ..body import build_body

        body = build_body()
        g = body.group(self.attrs["complex"])
        if g.muscle_names(body.model) != list(self.attrs["muscles"]) or float(body.model.opt.timestep) != self.attrs["timestep"]:
            raise BiolabError(f"{self.path} was made with another body (muscles or time step differ); "
                              "make it anew with `biolab synth motor`")
        tau = body.model.actuator_dynprm[g.actuators]
        return {"timestep": float(body.model.opt.timestep), "tau_act": tau[:, 0].tolist(), "tau_deact": tau[:, 1].tolist()}

    def read_chunk(self, i: int, rows: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """Inputs ``(m·S, F)`` and labels ``(m·S, M)`` float32 of chunk ``i``'s trials ``rows``;
        for a network trained on the objective (the coordination DNN's, the voluntary's with
        ``objective``) the samples are the K steps that recorded the problem, with its ``factor``
        ``(m·K, D, M+1)``, ``limits`` ``(m·K, D, D)`` and ``task`` ``(m·K, 3, D)``; a reflex on
        the objective reads the hold's K steps and adds the voluntary DNN's activations ``(m·K, M)``."""
        start, stop = self.bounds(i)
        pick = slice(None) if rows is None else rows
        if self.on_objective:
            return self._read_problems(start, stop, pick)
        steps = slice(self.first_step, None)
        v = np.asarray(self.group["voluntary"][start:stop])[pick][:, steps]
        v = v.reshape(-1, v.shape[-1])
        y = np.asarray(self.group["desired"][start:stop])[pick][:, steps]
        y = y.reshape(-1, y.shape[-1]).copy()
        v = np.ascontiguousarray(v[:, :-self.num_outputs])
        if self.part == "voluntary":
            return v, y
        x = np.asarray(self.group["reflex"][start:stop])[pick][:, steps]
        if self.base_model is not None:
            y -= self._base(v)
        return x.reshape(-1, x.shape[-1]), y

    def _base(self, voluntary: np.ndarray) -> np.ndarray:
        """The base (voluntary) model's activations for voluntary inputs ``(N, F)``."""
        import torch

        with torch.no_grad():
            return self.base_model(torch.from_numpy(np.ascontiguousarray(voluntary))).numpy()

    def _read_problems(self, start: int, stop: int, pick) -> tuple[np.ndarray, ...]:
        K, M, k0 = self.samples_per_row, self.num_outputs, self.first_problem
        every = slice(k0 * self.every, None, self.every)
        dofs = int(self.attrs["features"]["dofs"])
        voluntary = np.asarray(self.group["voluntary"][start:stop])[pick][:, every][:, :K]
        problem = [np.asarray(self.group[k][start:stop])[pick][:, k0:] for k in ("factor", "limits", "task")]
        problem = [a.reshape(-1, *a.shape[2:]) for a in problem]
        if self.part == "reflex":
            v = voluntary[..., :-M].reshape(-1, voluntary.shape[-1] - M)
            base = self._base(v)
            y = np.asarray(self.group["desired"][start:stop])[pick][:, every][:, :K].reshape(-1, M) - base
            x = np.asarray(self.group["reflex"][start:stop])[pick][:, every][:, :K]
            return (np.ascontiguousarray(x.reshape(-1, x.shape[-1])), np.ascontiguousarray(y), *problem, base)
        if self.part == "voluntary":
            inputs = [voluntary[..., :self.num_features]]
        else:
            inputs = [voluntary[..., 9:9 + 2 * dofs], np.asarray(self.group["torque"][start:stop])[pick]]
        if self.paced:
            act = voluntary[..., -M:]
            inputs.append(act)
            y = act + np.asarray(self.group["delta"][start:stop])[pick][:, every][:, :K]
        else:
            y = np.asarray(self.group["desired"][start:stop])[pick][:, every][:, :K]
        x = np.concatenate(inputs, axis=-1).reshape(-1, self.num_features)
        y = y.reshape(-1, M)
        return (np.ascontiguousarray(x), np.ascontiguousarray(y), *problem)

    def perturb(self, arrays, rng):
        """A paced coordination DNN's training samples with their current activations redrawn.

        In a share :data:`PACED_PERTURB_SHARE` of the samples, ``act`` (the last M inputs)
        becomes ``clip(act + c + σ ε, 0, 1)``: a common shift ``c ~ U(−s, s)`` and per-muscle
        noise ``ε ~ N(0, 1)`` of spread ``σ ~ U(0, s)``, ``s`` :data:`PACED_PERTURB_SPREAD`.
        Each sample is still a true problem: the force is affine in the activation, so the
        step's ``(C, d, B)`` does not depend on it, and only the bounds the output layer puts on
        the next activation move. Without the redraw the network only ever saw activations
        within the data's noise (0.02) of the teacher's and, driving the arm itself, let them
        sink (docs/motor_networks.md). The labels of redrawn samples are not the teacher's
        any more; the objective does not read them. Other parts: unchanged.
        """
        if not self.paced:
            return arrays
        x, *rest = arrays
        M = self.num_outputs
        n = len(x)
        redraw = rng.random(n) < PACED_PERTURB_SHARE
        spread = PACED_PERTURB_SPREAD
        shift = rng.uniform(-spread, spread, (n, 1))
        noise = rng.uniform(0.0, spread, (n, 1)) * rng.standard_normal((n, M))
        x = x.copy()
        x[redraw, -M:] = np.clip(x[redraw, -M:] + (shift + noise)[redraw], 0.0, 1.0)
        return (x, *rest)

    def static_objective(self, activation, factor, limits, task=None):
        """Per sample, the static optimisation's objective ``‖s‖² + w ‖a − a_rest‖²`` with
        ``s = C a − d + B μ`` and ``μ = argmin_{μ ≥ 0} ‖s‖²`` (torch tensors; ``factor`` is
        ``[C | d]``, ``limits`` is ``B``, module docstring), plus ``β ‖H s‖²`` with ``task``
        ``H`` (``Demand.task_factor``: the effector's share of the residual) and ``β`` the
        ``task_weight`` option. The gradient is the envelope theorem's: ``μ`` is solved without it
        (the limits push as the body's dynamics make them, whatever ``β``)."""
        residual = (factor[..., :-1] @ activation.unsqueeze(-1)).squeeze(-1) - factor[..., -1]
        B, mu = limit_forces(limits, residual)
        residual = residual + (B @ mu.unsqueeze(-1)).squeeze(-1)
        value = (residual ** 2).sum(-1) + self.effort_weight * ((activation - self.rest) ** 2).sum(-1)
        if task is not None and self.task_weight:
            value = value + self.task_weight * ((task @ residual.unsqueeze(-1)).squeeze(-1) ** 2).sum(-1)
        return value

    def _objective(self, activation, label, factor, limits, task, base=None):
        """The coordination DNN's ``objective``: :meth:`static_objective` relative to its value at
        the tone ``a = a_rest`` (module docstring), so the tone scores 1; with option ``loss``
        ``"log"`` the logarithm of that. ``label`` is not used: the network is not fitted to the
        teacher's activations. For the reflex, ``activation`` is its adjustment to ``base``, the
        voluntary DNN's activations, and the objective is that of ``clip(base + activation, 0, 1)``,
        what the controller applies."""
        if base is not None:
            activation = (base + activation).clamp(0.0, 1.0)
        tone = activation.new_full(activation.shape, self.rest)
        relative = (self.static_objective(activation, factor, limits, task)
                    / self.static_objective(tone, factor, limits, task).clamp_min(1e-12))
        return relative.clamp_min(1e-30).log() if self.log_loss else relative

    def validation_figure(self, mean: float) -> float:
        """The mean relative objective, or with ``loss`` ``"log"`` its geometric mean
        ``exp(mean log)``: both score the tone 1 and order epochs as the loss does."""
        return math.exp(mean) if self.log_loss else mean

    def __repr__(self) -> str:
        return (f"MotorData({str(self.path)!r}, {self.part}: {self.n:,} trials of {self.samples_per_row} "
                f"samples, {self.num_features} inputs → {self.num_outputs})")


def limit_forces(limits, residual, sweeps: int = LIMIT_SWEEPS):
    """Per sample, the one-sided limit forces ``μ ≥ 0`` that minimise ``‖residual + B μ‖²``.

    Parameters
    ----------
    limits
        ``(..., D, D)`` torch tensor: ``B`` of ``Demand.residual_factor``, one column per limit
        pressed, zero columns after them (a zero column's force stays 0).
    residual
        ``(..., D)`` ``C a − d``.
    sweeps
        Coordinate-descent sweeps over the limits (non-negative least squares; each step
        minimises exactly along one force, so the objective never rises). On a leg's recorded
        steps 4 sweeps already reach SciPy's ``nnls`` except on 0.2% of them, where two limits
        pull in nearly opposite directions and the exact optimum pits them against each other
        with forces of order 1e12 N·m; coordinate descent stops far short of those, so there
        the objective asks the muscles to do more than the teacher's optimisation did.

    Returns
    -------
    (B, μ)
        ``B`` cut to the widest sample's limits ``(..., D, L)`` and ``μ`` ``(..., L)``, without
        gradient.
    """
    import torch

    with torch.no_grad():
        present = limits.abs().sum(-2) > 0
        used = torch.nonzero(present.reshape(-1, present.shape[-1]).any(0))
        width = int(used.max()) + 1 if used.numel() else 0
        B = limits[..., :width]
        mu = residual.new_zeros(*residual.shape[:-1], width)
        if not width:
            return B, mu
        norms = (B * B).sum(-2).clamp_min(1e-30)
        r = residual.detach().clone()
        for _ in range(sweeps):
            for j in range(width):
                b = B[..., j]
                new = torch.where(present[..., j], (mu[..., j] - (b * r).sum(-1) / norms[..., j]).clamp_min(0.0), 0.0)
                r += b * (new - mu[..., j]).unsqueeze(-1)
                mu[..., j] = new
    return B, mu


def open_training_data(path, part: str, base_model=None, coordination_options: dict | None = None,
                       objective: bool = False) -> ChunkedData:
    """The dataset at ``path`` for network ``part``, whatever its kind (foveation, limb vision or motor).

    ``part`` is the eye (``left``/``right``) of a foveation or limb vision dataset, the network
    (``voluntary``/``reflex``/``coordination``) of a motor dataset; ``coordination_options``
    the coordination DNN's, ``objective`` the voluntary DNN's (:class:`MotorData`).
    """
    from .dataset import FORMAT as FOVEATION_FORMAT
    from .dataset import FoveationData
    from .limb import FORMAT as LIMB_FORMAT
    from .limb import LimbData

    fmt = None
    try:
        import zarr

        fmt = zarr.open_group(str(path), mode="r").attrs.get("format")
    except Exception:  # FoveationData gives the one-line error for a missing or foreign folder
        pass
    if isinstance(fmt, str) and fmt.startswith("biolab.motor/"):      # older versions: MotorData says so
        return MotorData(path, part, base_model, coordination_options, objective)
    if objective:
        raise BiolabError(f"{path} is a {fmt or FOVEATION_FORMAT} dataset; objective=True applies to a motor "
                          "voluntary DNN only")
    if coordination_options:
        raise BiolabError(f"{path} is a {fmt or FOVEATION_FORMAT} dataset; coordination options apply to a motor "
                          "coordination DNN only")
    if base_model is not None:
        raise BiolabError(f"{path} is a {fmt or FOVEATION_FORMAT} dataset; a base model applies to motor reflex networks only")
    if fmt == LIMB_FORMAT:
        return LimbData(path, eye=part)
    return FoveationData(path, eye=part)


def fit_motor(dataset_dir, out_dir, reflex: bool = True, coordination: bool = False, voluntary: bool = True,
              coordination_options: dict | None = None, voluntary_objective: bool = False,
              **kwargs) -> dict[str, Path]:
    """Train a complex's voluntary DNN, then its reflex DNN on the voluntary's residual, and
    optionally its coordination DNN.

    Parameters
    ----------
    dataset_dir
        A ``biolab.motor/2`` dataset (``biolab synth motor``).
    out_dir
        The run folder: ``voluntary/``, ``reflex/`` (and ``coordination/``), each a :func:`~biolab.train.fit` run
        (checkpoint, best ``model.pt``, log, plot); rerun to resume.
    reflex
        Also train the reflex DNN (it needs the voluntary DNN).
    coordination
        Also train the coordination DNN (``coordination/``; module docstring).
    voluntary
        Train the voluntary DNN (``False`` with ``coordination``: the coordination DNN alone).
    coordination_options
        The coordination DNN's :func:`coordination_options` (``paced``, ``task_weight``).
    voluntary_objective
        Train the voluntary DNN on the static optimisation's objective instead of its labels
        (:class:`MotorData`'s ``objective``), and its reflex on the same objective.
    **kwargs
        :func:`~biolab.train.fit` options (``epochs``, ``batch``, ``lr``, ``net``, …), for both.

    Returns
    -------
    dict
        ``{"voluntary": path, "reflex": path, "coordination": path}`` of the best model files
        (those trained).
    """
    from .trainer import fit

    out = Path(out_dir)
    if open_training_data(dataset_dir, "voluntary").__class__ is not MotorData:
        raise BiolabError(f"{dataset_dir} is not a {FORMAT} dataset; make one with `biolab synth motor`")
    if not voluntary and not coordination:
        raise BiolabError("nothing to train: without the voluntary DNN, ask for the coordination DNN")
    if coordination_options and not coordination:
        raise BiolabError("coordination options apply to the coordination DNN: ask for it too "
                          "(--coordination or --coordination-only)")
    if voluntary_objective and not voluntary:
        raise BiolabError("voluntary_objective trains the voluntary DNN: do not ask for the coordination DNN alone")
    paths = ({"voluntary": fit(dataset_dir, out / "voluntary", eye="voluntary", objective=voluntary_objective, **kwargs)}
             if voluntary else {})
    if reflex and voluntary:
        paths["reflex"] = fit(dataset_dir, out / "reflex", eye="reflex", base_model=paths["voluntary"],
                              objective=voluntary_objective, **kwargs)
    if coordination:
        paths["coordination"] = fit(dataset_dir, out / "coordination", eye="coordination",
                                    coordination_options=coordination_options, **kwargs)
    return paths
