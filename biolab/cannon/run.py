"""Many shots: ``biolab run cannon``'s engine, its files, its report, and resuming.

:func:`run_cannon` fires shots ``0 … n-1`` of a :class:`~biolab.cannon.CannonLoop` one after
another (each from the seated rest posture, so shot ``k`` depends only on the run's seed and
``k``), and writes into ``out``:

``config.json``   the loop's configuration and the models' digests;
``shots.jsonl``   one line per finished shot (its :class:`~biolab.cannon.ShotResult` and frames),
                  appended as it finishes: an interrupted run (Ctrl-C, a kill) keeps every
                  finished shot, and the same command resumes after the last one;
``shots.csv``     one row per shot; ``frames.csv`` one row per vision frame;
``metrics.json``  the summary (:meth:`CannonReport.summary`): interception rate over the shots
                  and against the bar, foveation error over time, saccade latency, head lag,
                  effort, and simulated against real time;
``cannon.gif``    the recorded shots (:class:`~biolab.cannon.video.VideoRecorder`).
"""

from __future__ import annotations

import csv
import json
from dataclasses import asdict
from pathlib import Path

import numpy as np

from ..data.store import file_sha256
from ..errors import BiolabError, check_range
from .loop import FOVEATED_DEG, STAGES, FrameLog, ShotResult

#: The issue's bar: share of 100 balls intercepted with the default models.
BAR = 0.95
#: What :func:`run_cannon` does with an output folder holding a run of another configuration.
OTHER_RUN = ("refuse", "move")
#: Time bins (s since launch) of the foveation error over time.
TIME_BINS_S = (0.0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.5)


class CannonReport:
    """The shots of a run and their summary; displays itself (foveation error over time,
    interceptions per aimed complex).

    Parameters
    ----------
    results:
        The :class:`~biolab.cannon.ShotResult` of each shot.
    config:
        The run's configuration (``config.json``).
    """

    def __init__(self, results: list[ShotResult], config: dict | None = None):
        self.results = list(results)
        self.config = dict(config or {})

    def summary(self) -> dict:
        """The metrics (module docstring) as a JSON-ready dict."""
        r = self.results
        if not r:
            return {"shots": 0}
        hits = np.array([s.intercepted for s in r])
        err = {f"{lo:g}-{hi:g}s": _median([e for s in r for f in s.frames if lo <= f.time < hi
                                            for e in (f.error_left, f.error_right)])
               for lo, hi in zip(TIME_BINS_S[:-1], TIME_BINS_S[1:])}
        per_aim = {}
        for s in r:
            a = per_aim.setdefault(s.aim, {"shots": 0, "intercepted": 0})
            a["shots"] += 1
            a["intercepted"] += int(s.intercepted)
        touched = {}
        for s in r:
            touched[s.touched] = touched.get(s.touched, 0) + 1
        sim, wall = sum(s.sim_time for s in r), sum(s.wall_time for s in r)
        return {
            "shots": len(r), "intercepted": int(hits.sum()), "interception_rate": float(hits.mean()),
            "bar": BAR, "bar_met": bool(len(r) >= 100 and hits.mean() >= BAR),
            "per_aim": per_aim, "touched": touched,
            "limb_matches_aim": float(np.mean([s.limb == s.aim for s in r])),
            # shots whose first limb handed the ball over to another (biolab.cannon.loop.HANDOVER_GAP_M)
            "handed_over": int(sum(bool(s.handed_from) for s in r)),
            "foveation_error_deg_median_by_time": err,
            "foveation_error_deg_median": _median([s.foveation_error for s in r]),
            "saccade_latency_s_median": _median([s.saccade_latency for s in r]),
            "foveated_share": float(np.mean([np.isfinite(s.foveation_error) and s.foveation_error < FOVEATED_DEG
                                             for s in r])),
            "aim_error_m_median": _median([s.aim_error for s in r]),
            "path_error_m_median": _median([s.path_error for s in r]),
            # a miss split into seeing (the plan's point off the ball) and doing (the limb off its plan)
            "missed": [{"index": s.index, "limb": s.limb, "touched": s.touched, "aim_error_m": s.aim_error,
                        "path_error_m": s.path_error, "clearance_m": s.clearance, "handed_from": s.handed_from}
                       for s in r if not s.intercepted],
            # the tracker's error of the ball now, over the frames where it is ready
            "track_error_m_median": _median([f.track_error for s in r for f in s.frames]),
            **_limb_vision(r),
            "networks_online": networks_online(self.config),
            "head_lag_deg_mean": float(np.mean([s.head_lag for s in r])),
            "effort_mean_activation": float(np.mean([s.effort for s in r])),
            "speed_m_s": [float(min(s.speed for s in r)), float(max(s.speed for s in r))],
            "simulated_s": sim, "wall_s": wall, "real_time_factor": sim / wall if wall else None,
            "stage_wall_s_per_simulated_s": {k: sum(x.stages.get(k, 0.0) for x in r) / sim for k in STAGES},
        }

    def figure(self):
        """Foveation error against time since launch, and interceptions per aimed complex."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(10, 3.6))
        FigureCanvasAgg(fig)
        ax, bx = fig.subplots(1, 2)
        for s in self.results:
            t = [f.time for f in s.frames]
            ax.plot(t, [0.5 * (f.error_left + f.error_right) for f in s.frames], lw=0.6, alpha=0.5,
                    color="tab:green" if s.intercepted else "tab:red")
        ax.set_yscale("log")
        ax.set_xlabel("time since launch (s)")
        ax.set_ylabel("foveation error, mean of both eyes (deg)")
        ax.set_title("green: intercepted, red: missed")
        s = self.summary()
        names = sorted(s.get("per_aim", {}))
        shots = [s["per_aim"][n]["shots"] for n in names]
        hit = [s["per_aim"][n]["intercepted"] for n in names]
        bx.bar(names, shots, color="0.8", label="shots")
        bx.bar(names, hit, color="tab:green", label="intercepted")
        bx.legend()
        rate = s.get("interception_rate", float("nan"))
        bx.set_title(f"{s.get('intercepted', 0)}/{s.get('shots', 0)} intercepted ({100 * rate:.0f}%; bar {100 * BAR:.0f}%)")
        fig.tight_layout()
        return fig

    def _repr_png_(self) -> bytes:
        from ..viz import figure_png

        return figure_png(self.figure())

    def __repr__(self) -> str:
        s = self.summary()
        if not s["shots"]:
            return "CannonReport(no shots)"
        return (f"CannonReport({s['intercepted']}/{s['shots']} intercepted, foveation error median "
                f"{s['foveation_error_deg_median']:.2f} deg, saccade latency {s['saccade_latency_s_median']:.3f} s, "
                f"effort {s['effort_mean_activation']:.3f}, {s['real_time_factor']:.2f}x real time)")

    def write(self, out) -> dict:
        """Write ``shots.csv``, ``frames.csv`` and ``metrics.json`` into ``out``; the summary."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        rows = [s.row() for s in self.results]
        _write_csv(out / "shots.csv", rows)
        _write_csv(out / "frames.csv", [asdict(f) for s in self.results for f in s.frames])
        summary = {**self.summary(), "config": self.config}
        (out / "metrics.json").write_text(json.dumps(summary, indent=1, default=_json))
        return summary


def networks_online(config: dict) -> dict:
    """The DNNs a run with ``config`` (:attr:`CannonLoop.config`) runs, by role, and how many of the
    paper's 20 (2 foveation, 8 limb vision, a voluntary and a reflex DNN per complex) that is; the
    neck's coordination DNN is the lab's own, not one of them."""
    neck = config.get("neck")
    roles = {"foveation": 2 if config.get("eyes") == "Foveation" else 0,
             "limb_vision": len(config.get("limb_vision", ())),
             "voluntary": len(config.get("limbs", {})) + (neck == "voluntary DNN"),
             "reflex": len(config.get("reflexes", ())),
             "coordination": int(neck == "coordination DNN")}
    return {**roles, "paper_dnns": roles["foveation"] + roles["limb_vision"] + roles["voluntary"] + roles["reflex"]}


def run_cannon(loop, n: int, out=None, progress: bool = True, video_shots=(), models=(),
               other_run: str = "refuse", limb_frames=None, limb_frames_radius_m: float | None = None) -> CannonReport:
    """Fire shots ``0 … n-1`` (resuming a run in ``out``) and write the run's files.

    Parameters
    ----------
    loop:
        The :class:`~biolab.cannon.CannonLoop`.
    n:
        Shots in total.
    out:
        Folder of the run's files (module docstring); None keeps nothing on disk.
    progress:
        A progress bar: shots, interceptions, simulated / real time.
    video_shots:
        Shots to record into ``out/cannon.gif``.
    models:
        Paths of the model files (left, right, then the neck's, the limbs' and the reflexes' when given; their
        digests go into ``config.json``, so that a rerun with other networks is refused).
    other_run:
        What to do when ``out`` holds a run of another configuration or other models:
        ``"refuse"`` (a one-line error) or ``"move"`` (rename that folder to
        ``<out>-<its configuration's digest>``, numbered ``-2``, ``-3``, … when that name is taken,
        say so, and start afresh: the main job's choice, whose folder an older version of the lab
        may have filled).
    limb_frames:
        A folder to record the loop's vision frames near each limb into, as limb vision training
        data (:class:`biolab.data.limb_frames.LimbFrames`: ``limb_frames/<limb>/``, continued
        shot by shot with the run; ``limb_frames_radius_m`` its distance, default
        :data:`~biolab.data.limb_frames.RADIUS_M`).
    """
    from tqdm.auto import tqdm

    from .video import VideoRecorder

    n = check_range("cannon", "balls", n, 1, 100000, integer=True)
    # one digest per model file, in order: both eyes' files are called model.pt
    config = {**loop.config, "models": [file_sha256(p)[:16] for p in models]}
    done = _resume(out, config, other_run) if out is not None else []
    results = [r for r in done if r.index < n]
    video_shots = [k for k in video_shots if k >= len(results)]
    recorder = VideoRecorder(video_shots) if video_shots and out is not None else None
    frames = None
    if limb_frames is not None:
        from ..data.limb_frames import RADIUS_M, LimbFrames

        frames = LimbFrames(limb_frames, loop, config, RADIUS_M if limb_frames_radius_m is None else limb_frames_radius_m)
    recorders = [r for r in (recorder, frames) if r is not None]
    loop.recorder = None if not recorders else (
        recorders[0] if len(recorders) == 1 else lambda *frame: [r(*frame) for r in recorders])
    bar = tqdm(total=n, initial=len(results), unit="ball", desc="cannon", disable=not progress)
    try:
        for k in range(len(results), n):
            result = loop.shoot(k)
            if frames is not None:     # before the shot is recorded: a resume re-fires it, and finds its frames
                frames.end_shot(k)
            results.append(result)
            if out is not None:
                with open(Path(out) / "shots.jsonl", "a") as f:
                    f.write(json.dumps(asdict(result), default=_json) + "\n")
            sim, wall = sum(r.sim_time for r in results), sum(r.wall_time for r in results)
            bar.set_postfix_str(f"intercepted {sum(r.intercepted for r in results)}/{len(results)}, "
                                f"sim/real {sim / max(wall, 1e-9):.2f}")
            bar.update(1)
    finally:
        bar.close()
        loop.recorder = None
    report = CannonReport(results, config)
    if out is not None:
        report.write(out)
        if recorder is not None:
            recorder.save(Path(out) / "cannon.gif")
    return report


def load_report(out) -> CannonReport:
    """The :class:`CannonReport` of the run in ``out`` (from its ``shots.jsonl``)."""
    out = Path(out)
    if not (out / "config.json").is_file():
        raise BiolabError(f"{out} holds no cannon run (no config.json); make one with `biolab run cannon -o {out}`")
    return CannonReport(_read_shots(out), json.loads((out / "config.json").read_text()))


def _resume(out, config: dict, other_run: str = "refuse") -> list[ShotResult]:
    import hashlib

    from tqdm.auto import tqdm

    if other_run not in OTHER_RUN:
        raise BiolabError(f"cannon: other_run={other_run!r} is not one of {', '.join(OTHER_RUN)}")
    out = Path(out)
    path = out / "config.json"
    if path.is_file():
        text = path.read_text()
        if json.loads(text) != json.loads(json.dumps(config, default=_json)):
            if other_run == "refuse":
                raise BiolabError(f"{out} holds a cannon run with another configuration or other models; "
                                  "give another -o folder or delete it")
            name = f"{out.name}-{hashlib.sha256(text.encode()).hexdigest()[:8]}"
            aside, k = out.with_name(name), 2
            while aside.exists():       # a run of that configuration kept before (versions gone back and forth)
                aside, k = out.with_name(f"{name}-{k}"), k + 1
            out.rename(aside)
            tqdm.write(f"cannon: {out} held a run with another configuration or other models; kept it as {aside}")
    out.mkdir(parents=True, exist_ok=True)
    if path.is_file():
        kept = _read_shots(out)
        # drop what follows the kept shots (a line cut by a kill) before appending to the file
        lines = (out / "shots.jsonl").read_text().splitlines()[:len(kept)] if kept else []
        tmp = out / "shots.jsonl.tmp"
        tmp.write_text("".join(line + "\n" for line in lines))
        tmp.replace(out / "shots.jsonl")
        return kept
    path.write_text(json.dumps(config, indent=1, default=_json))
    (out / "shots.jsonl").unlink(missing_ok=True)
    return []


def _read_shots(out: Path) -> list[ShotResult]:
    results = []
    path = out / "shots.jsonl"
    if not path.is_file():
        return results
    for line in path.read_text().splitlines():
        try:
            row = json.loads(line)
        except json.JSONDecodeError:      # a line cut by a kill: that shot is fired again
            break
        tuples = ("gaze_left", "gaze_right", "delta_left", "delta_right", "limb_cue_errors", "limb_cues")
        frames = [FrameLog(**{**f, **{k: tuple(f[k]) for k in tuples if k in f}}) for f in row.pop("frames")]
        results.append(ShotResult(**row, frames=frames))
    # keep only the contiguous run of shots from 0 (what a resume continues)
    kept = []
    for r in results:
        if r.index != len(kept):
            break
        kept.append(r)
    return kept


def _limb_vision(results) -> dict:
    """What the limb vision DNNs gave the tracker: how many estimates, their error (m), per limb
    too, and the tracker's own error at those frames (what they were fused into); {} without any."""
    frames = [f for s in results for f in s.frames if f.limb_cue_errors]
    if not frames:
        return {}
    errors = np.concatenate([f.limb_cue_errors for f in frames])
    by_limb = {}
    for f in frames:
        for limb, e in zip(f.limb_cues, f.limb_cue_errors):
            by_limb.setdefault(limb, []).append(e)
    return {"limb_vision_cues": int(len(errors)), "limb_vision_error_m_median": float(np.median(errors)),
            "limb_vision_error_m_p95": float(np.percentile(errors, 95)),
            "limb_vision_by_limb": {k: {"cues": len(v), "error_m_median": float(np.median(v))}
                                    for k, v in sorted(by_limb.items())},
            "limb_vision_track_error_m_median": _median([f.track_error for f in frames])}


def _write_csv(path: Path, rows: list[dict]) -> None:
    with open(path, "w", newline="") as f:
        if not rows:
            return
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _median(values) -> float:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    return float(np.median(v)) if len(v) else float("nan")


def _json(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.bool_):
        return bool(v)
    raise TypeError(f"not JSON: {type(v)}")
