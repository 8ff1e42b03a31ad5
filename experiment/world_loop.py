"""A world's closed loop without ROS: what the nodes put between the truth and the controller, from their own tables.

``experiment.closed_loop.run_closed_loop`` runs the cores the nodes wrap with the nodes'
lockstep timing. This module gives it a world (config/worlds/<name>.yaml) as run_experiment.py gives it to the
nodes: every node's parameters are its table's defaults, then config/<package>.yaml, then the world, then the
run's seed (noise_seed and plant_seed + seed, as run_experiment.py sets them), and from them

* the plant (payload, inertia errors, friction: gen3_sim.dynamics.plant_errors_from_params, as sim_node),
* the command path (delay, jitter: gen3_sim.command_path.CommandPath, as sim_node),
* the joint encoders (gen3_sim.sensors.JointEncoders, as sim_node),
* the base motion the controller is given: in a world with the estimator, the hull IMU and RTK GNSS of
  gen3_sim.sensors measured on the bag's truth (as the sim holds it: closed_loop.truth_samples) and fused by
  usv_motion_player.estimator in stamp order, as sim_node and usv_state_estimator do it (a fix stamped at or before
  an IMU sample is used before it; a fix through the NavSatFix's latitude/longitude/height and back,
  gen3_sim.sensors.gnss_as_received); each estimate carries its IMU sample's stamp and the attitude as the node
  publishes it (rotations.rotation_quat_xyzw). Without the estimator: the bag's truth, as the player relays it.

The estimated base motion does not depend on the arm, so it is computed once per (bag, world, seed) and reused by
every controller of a sweep (``world_inputs``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def _yaml(name: str, node: str) -> dict:
    import yaml

    return yaml.safe_load((ROOT / "config" / name).read_text())[node]["ros__parameters"]


def defaults(table: dict) -> dict:
    """A node table's defaults (the workspace's packages are importable only once a caller set its path)."""
    from usv_arm_common.node_utils import defaults as table_defaults

    return table_defaults(table)


def sim_values(world, seed: int = 1) -> dict:
    """sim_node's parameters in this world for the run of this seed (run_experiment.py's node_params)."""
    from gen3_sim.params import PARAMS

    v = {**defaults(PARAMS), **_yaml("gen3_sim.yaml", "sim_node"), **world.params("sim_node")}
    w = world.params("sim_node")
    v["noise_seed"] = int(w.get("noise_seed", 0)) + seed
    v["plant_seed"] = int(w.get("plant_seed", 0)) + seed
    return v


def controller_values(world, kind: str, node: str | None = None, **overrides) -> dict:
    """A controller node's parameters in this world (its table, config/arm_mpc_controller.yaml, the world); the
    node is the one that runs ``kind`` (ik_node, dls_node, mpc_node) unless ``node`` says otherwise."""
    from arm_mpc_controller.params import node_for, spec_for

    node = node or node_for(kind)
    v = {**defaults(spec_for(node)), **_yaml("arm_mpc_controller.yaml", node), **world.params(node)}
    v.update(controller=kind, **overrides)
    return v


def observer_params(world, **overrides):
    """ObserverParams of observer_node in this world."""
    from dataclasses import replace

    from uncertainty_observer.params import PARAMS, observer_params as from_values

    v = {**defaults(PARAMS), **_yaml("uncertainty_observer.yaml", "observer_node"), **world.params("observer_node")}
    return replace(from_values(v), **overrides)


def _closed_loop():
    from experiment import closed_loop

    return closed_loop


def hull_sensors(sim: dict, gnss_dropouts=()) -> dict:
    """The hull sensors of sim_node's parameters ({'imu', 'gnss', 'heading', 'mag'}: those enabled)."""
    from gen3_sim.sensors import hull_sensors_from_params

    s = dict(sim)
    if gnss_dropouts:
        s["gnss_dropouts_s"] = [x for d in gnss_dropouts for x in d]
    return hull_sensors_from_params(s)


# The order the estimator node applies aiding measurements of equal stamps in (estimator_node.EstimatorNode.aids),
# all before the IMU sample of that stamp.
AID_ORDER = ("gnss", "heading", "mag")


def estimated_base(track, world, seed: int = 1, duration_s: float | None = None, *, initial_rpy=None,
                   gnss_enabled: bool | None = None, gnss_dropouts=()) -> tuple[object, dict]:
    """The estimator's output on the world's hull sensors measuring the bag's truth (sim time = bag time).

    Returns the samples and the estimator's counters. gnss_enabled False: the IMU alone (no receivers, the heading
    pair neither: the estimator configured without them, its yaw from the gyro); gnss_dropouts: outages
    (start, end) [s] added to the world's."""
    from gen3_sim.sensors import gnss_as_received, heading_as_received
    from usv_arm_common.rotations import rotation_quat_xyzw
    from usv_motion_player.estimator import UsvStateEstimator
    from usv_motion_player.estimator_params import estimator_params

    sim = sim_values(world, seed)
    sensors = hull_sensors(sim, gnss_dropouts)
    imu = sensors.get("imu")
    if imu is None:
        raise ValueError(f"world '{world.name}': the estimator needs the simulated hull IMU (sim_node imu_enabled)")
    ev = estimator_values(world, seed)
    if gnss_enabled is False:  # a vessel without receivers: the estimator configured so (no fix, no heading pair)
        sensors.pop("gnss", None)
        sensors.pop("heading", None)
        ev = {**ev, "gnss_topic": "",
              "heading_aiding": "none" if ev["heading_aiding"] == "gnss_heading" else ev["heading_aiding"]}
    if initial_rpy is None and ev["initial_attitude"] == "given":  # as the node starts
        initial_rpy = ev["initial_rpy"]
    est = UsvStateEstimator(estimator_params(ev), initial_rpy=initial_rpy)
    # what the node subscribes to (estimator_node: the GNSS if it has a topic, the heading source it is told)
    used = {"gnss": bool(ev["gnss_topic"]), "heading": ev["heading_aiding"] == "gnss_heading" and bool(ev["heading_topic"]),
            "mag": ev["heading_aiding"] == "magnetometer" and bool(ev["mag_topic"])}
    aids = [(k, sensors[k]) for k in AID_ORDER if k in sensors]
    end_ns = int((duration_s if duration_s is not None else track.duration - 0.5) * 1e9)
    # The truth as the sim holds it (its samples, stamps and interpolation), a second past the last sample
    # measured: the sensors measure it at their own instants.
    truth = _closed_loop().truth_samples(track, 0.0, end_ns * 1e-9 + 1.0, sim["base_stale_s"])
    cols = {k: [] for k in ("t", "p", "quat", "v_body", "w_body", "a_body")}
    while True:
        r_imu = imu.next_release_ns()
        if aids:
            r, i, kind, sensor = min((s.next_release_ns(), i, k, s) for i, (k, s) in enumerate(aids))
            if r <= r_imu:  # an aiding sample stamped <= the IMU sample is used before it
                s = sensor.sample(truth.at(sensor.next_measured_ns())[0])
                if not used[kind]:
                    continue
                if kind == "gnss":  # through the sim's NavSatFix and the node's conversion back
                    pos, sigma = gnss_as_received(s, sim["gnss_datum"], ev["gnss_datum"])
                    est.gnss(s.stamp_ns, pos, sigma)
                elif kind == "heading":
                    est.heading(s.stamp_ns, *heading_as_received(s))
                else:
                    est.magnetometer(s.stamp_ns, s.field)
                continue
        if r_imu > end_ns:
            break
        s = imu.sample(truth.at(imu.next_measured_ns())[0])
        # the sensor_msgs/Imu fields are doubles: the node gets the sample's numbers as they are
        o = est.imu(s.stamp_ns, s.gyro, s.accel)
        if not est.ready:  # the node publishes nothing while the estimator aligns
            continue
        for k, v in (("t", o.stamp_ns * 1e-9), ("p", o.p), ("quat", rotation_quat_xyzw(o.R)), ("v_body", o.v_body),
                     ("w_body", o.w_body), ("a_body", o.a_body)):
            cols[k].append(v)
    arr = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    return _closed_loop().BaseFeed(**arr), dict(est.stats)


def estimator_values(world, seed: int = 1, surveyed: bool = True) -> dict:
    """usv_state_estimator's parameters in this world for the run of this seed (its table,
    config/usv_motion_player.yaml, the world, then the world's survey errors drawn for the seed: what the
    estimator is told of the installation, as run_experiment.py gives it; surveyed False: the true figures)."""
    from usv_motion_player.estimator_params import PARAMS as EST

    v = {**defaults(EST), **_yaml("usv_motion_player.yaml", "usv_state_estimator"),
         **world.params("usv_state_estimator")}
    return world.surveyed(v, seed) if surveyed else v


def survey_overrides(world, seed: int) -> dict:
    """The estimator's parameters the survey changes for this seed (run_experiment.py writes them for the node)."""
    true, told = estimator_values(world, seed, surveyed=False), estimator_values(world, seed)
    return {k: v for k, v in told.items() if v != true[k]}


@dataclass
class WorldInputs:
    """What run_closed_loop needs for one (bag, world, seed), apart from the controller's config."""

    world: object
    seed: int
    sim: dict                 # sim_node's parameters
    base: object              # what the controller is given (closed_loop.BaseFeed)
    sim_kwargs: dict

    def command_path(self):
        from gen3_sim.command_path import CommandPath

        s = self.sim
        return CommandPath(s["command_delay_s"], s["command_jitter_s"], s["command_hold_period_s"],
                           s["command_hold_phase_s"], step_ns=int(round(s["physics_dt"] * 1e9)),
                           seed=s["plant_seed"])

    def encoders(self):
        from gen3_sim.sensors import encoders_from_params

        return encoders_from_params(self.sim)


def plant_kwargs(sim: dict) -> dict:
    """ArmOnMovingBase's keyword arguments from sim_node's parameters (the plant the node builds)."""
    from gen3_sim.dynamics import plant_errors_from_params
    from gen3_sim.params import drive_T_m
    from usv_arm_common.model import KORTEX_DRIVER_ACCELERATION_LIMITS, KORTEX_DRIVER_VELOCITY_LIMITS

    kortex = sim["limits_profile"] == "kortex_driver"
    return {"q0": tuple(sim["initial_joint_positions"]), "dt": sim["physics_dt"], "T_m": drive_T_m(sim),
            "T_i": sim["servo_T_i"], "armature": sim["armature"], "soft_limit_time": sim["soft_limit_time"],
            "gravity_compensation": sim["gravity_compensation"], "base_offset_xyz": tuple(sim["base_offset_xyz"]),
            "base_offset_rpy": tuple(sim["base_offset_rpy"]), "plant": plant_errors_from_params(sim),
            "velocity_limits": KORTEX_DRIVER_VELOCITY_LIMITS if kortex else None,
            "acceleration_limits": KORTEX_DRIVER_ACCELERATION_LIMITS if kortex else None}


def world_inputs(track, world, seed: int = 1, duration_s: float | None = None) -> WorldInputs:
    sim = sim_values(world, seed)
    if world.estimator:
        base, _ = estimated_base(track, world, seed, duration_s)
    else:
        base = _closed_loop().BaseFeed.of_track(track)
    return WorldInputs(world, seed, sim, base, plant_kwargs(sim))


def run_world(track, inputs: WorldInputs, kind: str, duration_s: float, warmup_s: float, *, bag_path=None,
              observer_overrides: dict | None = None, trace=None, **overrides):
    """One controller in this world on this bag: run_closed_loop with the nodes' parameters (and overrides)."""
    from arm_mpc_controller.params import config_from_params
    from experiment.closed_loop import run_closed_loop

    extra = {"oracle_bag_path": str(bag_path)} if kind == "oracle" and bag_path else {}
    cfg = config_from_params(controller_values(inputs.world, kind, **overrides, **extra))
    obs = observer_params(inputs.world, **(observer_overrides or {}))
    return run_closed_loop(track, cfg, duration_s, warmup_s, sim_kwargs=inputs.sim_kwargs, observer_params=obs,
                           command_path=inputs.command_path(), encoders=inputs.encoders(),
                           # without an estimator the loop feeds the bag's truth itself (and has no sensing floor)
                           base_samples=inputs.base if inputs.world.estimator else None, trace=trace,
                           true_tm_period_s=inputs.sim["true_time_constants_period_s"],
                           base_stale_s=inputs.sim["base_stale_s"])
