"""observer_node's parameters: the table (defaults, documentation, checks) and what is built from its values.

No rclpy here: the benches, the experiment and docs/generate_parameters.py read the table without ROS.
"""
from __future__ import annotations

import numpy as np

from uncertainty_observer.observer import ESTIMATORS, ObserverParams, default_L
from usv_arm_common.node_utils import Param, each, non_negative, positive


def model_inertia(model=None):
    """q -> M(q) + diag(armature) of the shared Gen3 model (usv_arm_common.model.load_gen3_model), for the tick fit's
    pose (observer.py). It is the nominal model the controllers use; no simulator state enters."""
    if model is None:
        from usv_arm_common.model import load_gen3_model

        model = load_gen3_model()
    arm = np.asarray(model.armature, dtype=float)

    def inertia(q):
        M = model.mass_matrix(q)
        M[np.diag_indices(M.shape[0])] += arm
        return M

    return inertia


NODE_NAME = "observer_node"
JOINTS = [f"joint_{i}" for i in range(1, 8)]
_D = ObserverParams()
_L_DEFAULT = [float(x) for x in default_L([5.2, 5.2, 5.2, 5.2, 10.0, 10.0, 10.0], _D.T_min)]


def _int_ge0(v):
    return None if isinstance(v, int) and v >= 0 else "an integer >= 0"


def _bool(v):
    return None if isinstance(v, bool) else "true or false"


def _int_gt0(v):
    return None if isinstance(v, int) and v > 0 else "an integer > 0"


def _one_of(options):
    def check(v):
        return None if v in options else "one of " + ", ".join(options)
    return check


OBSERVER_KEYS = ("estimator", "lambda0", "lambda1", "lambda2", "t_c", "T_min", "T_max", "T_m_nominal",
                 "command_delay_s", "estimate_delay", "delay_search_s", "window_s", "fit_window_s",
                 "excitation_threshold", "prior_ticks", "stick_velocity", "feedback_exclusion_s", "outlier_ratio",
                 "solve_every", "T_m_filter_s", "gap_reset_s")


def observer_params(values: dict) -> ObserverParams:
    """ObserverParams from the node's parameter values (also for the benches, which read config/*.yaml)."""
    return ObserverParams(**{k: values[k] for k in OBSERVER_KEYS}, L=tuple(values["L"]))


PARAMS = {
    "joint_names": Param(JOINTS, "joints to observe, matched by name in every message"),
    "joint_states_topic": Param("/joint_states", "measured joint states (sensor_msgs/JointState)"),
    "joint_state_batch_topic": Param("", "lockstep simulation only: read a control period's joint states as one "
                                     "trajectory_msgs/JointTrajectory from this topic (gen3_sim's "
                                     "joint_state_batch_topic; usv_arm_common.joint_state_batch) instead of "
                                     "joint_states_topic: the same samples, one delivery per period ('' = "
                                     "joint_states_topic; a real robot has no batch)"),
    "command_topic": Param("/arm/joint_velocity_command", "velocity commands q̇_d (JointState name + velocity)"),
    "output_topic": Param("/uncertainty_observer/time_constants",
                          "estimate: JointState, frame_id T_m, position = T_m, velocity = its std, effort = κ1"),
    "diagnostics_topic": Param("/diagnostics", "diagnostic_msgs/DiagnosticArray"),
    "realtime_batching": Param(True, "real time: take the joint states and commands in a batch on the control "
                               "period's timer, in the order they were received (usv_arm_common.intake: the same "
                               "sequence as one callback each, at a fraction of the CPU); false: one callback "
                               "per message"),
    "timing_topic": Param("/uncertainty_observer/timing",
                          "real time: per estimate, std_msgs/Float64MultiArray [stamp, newest joint state "
                          "received, published] (usv_arm_common.timing; '' = none)"),
    "mode": Param("lockstep", "lockstep: publish the estimate of each tick t_k once the joint states up to it are "
                  "in (deterministic); realtime: a timer publishes once per t_c of ROS time, whatever the stamps",
                  _one_of(("lockstep", "realtime"))),
    "t_c": Param(_D.t_c, "control period [s]: one estimate per period", positive),
    "command_time": Param("stamp", "when a command takes effect (plus command_delay_s): stamp, its header stamp "
                          "(lockstep: the drive acts on it then); arrival, when it reached this node, on the joint "
                          "states' clock (real time, with the observer on the robot's computer: the driver gets it "
                          "at the same moment, so the computer's own scheduling latency is measured, not assumed)",
                          _one_of(("stamp", "arrival"))),
    "estimator": Param(_D.estimator, "T_m estimator: tick_fit (the project's: the kinks at the command switches, "
                       "joints coupled) or paper (eq. 4 and T_m from kappa1 per period, as the paper derives it)",
                       _one_of(ESTIMATORS)),
    "lambda0": Param(_D.lambda0, "eq. (4) gain on L^(1/3) (standard 2 or 3)", positive),
    "lambda1": Param(_D.lambda1, "eq. (4) gain on L^(1/2) (standard 1.5)", positive),
    "lambda2": Param(_D.lambda2, "eq. (4) gain on L (standard 1.1)", positive),
    "L": Param(_L_DEFAULT, "eq. (4) bound on |z''| per joint [rad/s^3]: acceleration limit / T_min",
               each(positive, 7)),
    "T_min": Param(_D.T_min, "lower bound of T_m [s]", positive),
    "T_max": Param(_D.T_max, "upper bound of T_m [s]", positive),
    "T_m_nominal": Param(_D.T_m_nominal, "start value of T_m and the tick fit's prior [s]", positive),
    "command_delay_s": Param(_D.command_delay_s, "time from a command's stamp to its effect at the drive [s] (the "
                             "robot's command latency, measured or documented)", non_negative),
    "estimate_delay": Param(_D.estimate_delay, "refine the command delay online within +-delay_search_s", _bool),
    "delay_search_s": Param(_D.delay_search_s, "half-width of the online delay search [s] (< window_s)",
                            non_negative),
    "window_s": Param(_D.window_s, "half-width of a command switch's window in the tick fit [s] (< t_c)", positive),
    "fit_window_s": Param(_D.fit_window_s, "forgetting time constant of the pooled fits [s]", positive),
    "excitation_threshold": Param(_D.excitation_threshold,
                                  "min RMS command step (tick fit) or |q̇_0 - q̇_d| (paper) [rad/s] for T_m to "
                                  "update (else held)", non_negative),
    "prior_ticks": Param(_D.prior_ticks, "weight of the prior (nominal lag per joint) in switches of 5 mrad/s",
                         positive),
    "stick_velocity": Param(_D.stick_velocity, "a joint whose |velocity| in a window falls below this [rad/s] "
                            "(or changes sign) is left out of that window: friction", non_negative),
    "feedback_exclusion_s": Param(_D.feedback_exclusion_s, "joint states this close before a command's stamp are "
                                  "left out of its window (the controller reacted to their noise) [s]",
                                  non_negative),
    "outlier_ratio": Param(_D.outlier_ratio, "a window whose residual exceeds this many times the recent median "
                           "is down-weighted", positive),
    "solve_every": Param(_D.solve_every, "switch windows between two solutions of the pooled tick fit", _int_gt0),
    "decouple_with_model": Param(True, "fit on M(q) q̇ with the shared Gen3 model's nominal M(q) (q from "
                                 "/joint_states), so T_m follows the pose; false = a pose-independent fit", _bool),
    "T_m_filter_s": Param(_D.T_m_filter_s, "low-pass time constant of the published T_m [s] (0 = none)",
                          non_negative),
    "gap_reset_s": Param(_D.gap_reset_s, "a gap between joint states longer than this resets the observer [s]",
                         positive),
    "command_timeout_s": Param(0.05, "time a joint state waits for its command before the last one is held "
                               "(period flagged stale) [s]: ROS time (realtime); in lockstep, sim time while no command publisher is "
                               "matched, else it waits on evidence (observer_node.py)",
                               positive),
    "max_buffer": Param(200, "joint states buffered while waiting for commands", _int_gt0),
    "clock_reset_s": Param(1.0, "a stamp this far behind the last one is a clock reset (restart) [s]", positive),
    "diagnostics_period_s": Param(1.0, "sim time between /diagnostics messages [s]", positive),
}


def check_values(values: dict) -> None:
    """The rules the table's per-key checks cannot see (ValueError naming the parameter), in the node's order."""
    names = list(values["joint_names"])
    if len(names) != 7 or len(set(names)) != 7:
        raise ValueError("parameter 'joint_names' must name 7 distinct joints")
    observer_params(values).check()
    if values["command_time"] == "arrival" and values["mode"] == "lockstep":
        raise ValueError("parameter 'command_time' is 'arrival'; it needs mode 'realtime' (lockstep pairs by stamp, "
                         "deterministically)")
    if values.get("joint_state_batch_topic") and values["mode"] != "lockstep":
        raise ValueError("parameter 'joint_state_batch_topic' is set; it needs mode 'lockstep' (the simulator "
                         "batches a period's samples only there): set it to '' in real time")
