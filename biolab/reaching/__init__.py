"""Reaching and kicking: a complex's end effector driven to a visible target, recorded and pictured.

>>> from biolab.body import build_body
>>> from biolab.reaching import draw_reach, run_reach, ReachSequence
>>> body = build_body()
>>> reach = draw_reach(body, "left_arm", np.random.default_rng(0))
>>> episode = run_reach(body, reach, frame_times=(0, 0.3, 0.6, 1.0))   # the teacher by default
>>> ReachSequence.render(body, episode)       # the paper's Fig. 8: frames, muscles by activation

Modules: :mod:`.episode` (the protocol, policies, recording), :mod:`.sequence` (frames rendered
through the bridge), :mod:`.plots` (distance curves, final-error histograms), :mod:`.cli`
(``biolab body reach``).
"""

from .episode import (COMPLEXES, FRAME_TIMES, Policy, Reach, ReachEpisode, State, draw_reach, look_at,
                      reach_episodes, run_reach, show_target, start_reach, teacher_policy)
from .plots import ReachErrors, plot_distances, plot_final_errors
from .sequence import ReachSequence

__all__ = ["COMPLEXES", "FRAME_TIMES", "Policy", "Reach", "ReachEpisode", "ReachErrors", "ReachSequence",
           "State", "draw_reach", "look_at", "plot_distances", "plot_final_errors", "reach_episodes",
           "run_reach", "show_target", "start_reach", "teacher_policy"]
