"""Motor control: muscle activations that move the body's neuromuscular complexes.

The teacher (:class:`Teacher`) turns a target for a complex (a hand or foot position, a head
orientation) into muscle controls by inverse dynamics and bounded static optimisation; it is the
source of training data for the motor networks and the baseline they are compared with.
:class:`HeadController` is the teacher set up to turn the head to a gaze direction with the neck
muscles, every control step.
"""

from .evaluate import ReachReport, draw_reach, reach_trials, start_random_reach
from .features import MotorFeatures
from .head import HeadController, gaze_angles, gaze_direction, head_roll, max_head_moments, neck_posture
from .head_trials import HeadTurnReport, head_turn_trials
from .policy import MOTOR_TONE, CoordinationPolicy, DesiredPolicy, MotorController, NetworkPolicy, TeacherPolicy, motor_teacher
from .muscles import (activation_bounds, ctrl_for_activation, force_affine, moment_matrix,
                      muscle_actuators)
from .static_opt import Solution, solve_activations
from .teacher import Command, Demand, MinimumJerk, Teacher, look_rotation
from .workspace import sample_posture, satisfy_joint_equalities

__all__ = ["Command", "Demand", "HeadController", "HeadTurnReport", "gaze_angles", "gaze_direction", "head_roll",
           "head_turn_trials", "max_head_moments", "neck_posture", "CoordinationPolicy", "MotorController", "MotorFeatures", "NetworkPolicy", "ReachReport", "TeacherPolicy",
           "motor_teacher", "DesiredPolicy", "MOTOR_TONE", "start_random_reach", "draw_reach", "reach_trials", "MinimumJerk", "Solution", "Teacher", "activation_bounds", "ctrl_for_activation",
           "force_affine", "look_rotation", "moment_matrix", "muscle_actuators", "sample_posture", "satisfy_joint_equalities",
           "solve_activations"]
