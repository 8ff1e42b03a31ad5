"""lockstep.TickInputs alone (no ROS): which inputs a tick waits for, what the law is given, timeouts, halts."""
import os
import subprocess
import sys

import numpy as np

from arm_mpc_controller.lockstep import TickInputs
from arm_mpc_controller.status import (HALT_BAD_JOINT_STATE, HALT_BASE_STALE, HALT_JOINT_STATE_STALE, HALT_NO_BASE,
                                       HALT_NONE)

TC = 10_000_000
POSE = (np.zeros(3), np.array([0.0, 0.0, 0.0, 1.0]))
TWIST = (np.zeros(3), np.zeros(3))
JS = (np.zeros(7), np.zeros(7))


class Law:
    """What TickInputs asks of a controllers.Controller; records the calls."""

    def __init__(self, needs_base=True, uses_T_m=True, predictor="ar"):
        self.needs_base, self.uses_T_m = needs_base, uses_T_m
        self.predictor = type("P", (), {"name": predictor})()
        self.fed, self.prepared, self.prepared_base = [], [], []

    def add_base_sample(self, t, p, q, v, w, a):
        self.fed.append(round(t * 1e9))
        return True

    def prepare(self, t, q, qd, base_view=None):
        self.prepared.append((round(t * 1e9), base_view))
        return ("prepared", round(t * 1e9))

    def prepare_base(self, t):
        self.prepared_base.append(round(t * 1e9))
        return ("base", round(t * 1e9))


class Wall:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def make(law=None, subscribers=1, **kw):
    wall = Wall()
    counts = {k: 0 for k in ("base_wait_timeouts", "T_m_wait_timeouts", "T_m_stale_ticks", "future_base_held")}
    args = dict(lockstep=True, t_c_ns=TC, tm_lag_ns=TC, wants_T_m=True, input_timeout_s=2.0, startup_timeout_s=60.0,
                min_command_subscribers=0, js_timeout_ns=100_000_000, base_timeout_ns=200_000_000)
    args.update(kw)
    inputs = TickInputs(law or Law(), counts=counts, command_subscribers=lambda: subscribers, wall=wall, **args)
    return inputs, counts, wall


def base(inputs, ns):
    inputs.add_pose(ns, POSE)
    inputs.add_twist(ns, TWIST)


def test_a_tick_waits_for_pose_and_twist_up_to_it_and_the_law_gets_only_those():
    inp, counts, _ = make(wants_T_m=False)
    inp.ticks[0] = JS
    assert inp.next_ready() is None  # no base yet
    inp.add_pose(0, POSE)
    assert inp.next_ready() is None  # the twist of t_0 is missing
    inp.add_twist(5 * TC, TWIST)     # the twist topic has passed t_0, but the pose of t_0 has no twist
    inp.add_twist(0, TWIST)
    base(inp, 2 * TC)
    assert inp.next_ready() == 0
    js, prepared, tm = inp.take(0)
    assert js is JS and prepared is None and tm is None
    assert inp.law.fed == [0] and inp.base_fed_ns == 0 and inp.last_tick_ns == 0
    assert counts["future_base_held"] == 2  # 2 t_c and 5 t_c stay for their ticks


def test_the_T_m_of_the_tick_before_is_waited_for_and_an_observer_never_heard_times_out_once():
    inp, counts, wall = make()
    base(inp, 0)
    base(inp, 3 * TC)
    inp.ticks[0] = JS
    assert inp.next_ready() is None and inp.waits_only_for_T_m
    assert inp.law.prepared == [(0, None)]  # its T_m-free part is prepared while it waits
    wall.t += 60.0  # the start-up timeout: the observer is declared absent
    assert inp.next_ready() == 0 and inp.observer_absent and counts["T_m_wait_timeouts"] == 1
    _, prepared, tm = inp.take(0)
    assert prepared == (0, ("prepared", 0)) and tm is None and counts["T_m_stale_ticks"] == 1
    inp.ticks[TC] = JS
    assert inp.next_ready() == TC  # absent: later ticks do not wait
    inp.add_time_constants(TC, (np.full(7, 0.05), None))  # heard again: the next tick waits for its T_m again
    assert not inp.observer_absent
    inp.take(TC)
    inp.ticks[2 * TC] = JS
    assert inp.next_ready() == 2 * TC and inp.tm_stamp(2 * TC) == TC  # tick 2 uses the T_m of tick 1
    assert inp.take(2 * TC)[2][0][0] == 0.05


def test_tick_0_waits_for_the_command_subscribers_until_the_start_up_timeout():
    inp, _, wall = make(law=Law(needs_base=False), subscribers=1, min_command_subscribers=3, wants_T_m=False)
    inp.ticks[0] = JS
    assert inp.next_ready() is None
    wall.t += 59.0
    assert inp.next_ready() is None
    wall.t += 1.0
    assert inp.next_ready() == 0


def test_a_base_given_up_on_is_not_waited_for_again_until_a_sample_comes():
    inp, counts, wall = make(wants_T_m=False)
    base(inp, 0)
    inp.ticks[0] = JS
    inp.take(inp.next_ready())
    inp.ticks[TC] = JS
    assert inp.next_ready() is None
    wall.t += 2.0
    assert inp.next_ready() == TC and inp.base_absent and counts["base_wait_timeouts"] == 1
    inp.take(TC)
    inp.ticks[2 * TC] = JS
    assert inp.next_ready() == 2 * TC and counts["base_wait_timeouts"] == 1
    inp.take(2 * TC)
    base(inp, 3 * TC)
    assert not inp.base_absent


def test_the_next_tick_s_base_part_is_prepared_ahead_once_its_samples_are_in():
    inp, _, _ = make(wants_T_m=False)
    base(inp, 0)
    inp.ticks[0] = JS
    inp.take(inp.next_ready())
    assert inp.next_ready() is None and inp.law.prepared_base == []  # the base of t_1 is not in yet
    base(inp, TC)
    assert inp.next_ready() is None and inp.law.prepared_base == [TC] and inp.law.fed == [0, TC]
    assert inp.base_view(2 * TC) is None and inp.base_ahead is None  # for its own tick only, used once
    inp.next_ready()  # made again: no sample new to feed
    assert inp.law.prepared_base == [TC, TC] and inp.law.fed == [0, TC] and inp.base_view(TC) == ("base", TC)


def test_halt_reasons_in_the_tick_s_own_time():
    inp, _, _ = make()
    assert inp.halt_reason(0, False, 0) == HALT_BAD_JOINT_STATE
    assert inp.halt_reason(0, True, 100_000_001) == HALT_JOINT_STATE_STALE
    assert inp.halt_reason(0, True, 0) == HALT_NO_BASE
    inp.base_fed_ns = 0
    assert inp.halt_reason(200_000_000, True, 0) == HALT_NONE
    assert inp.halt_reason(200_000_001, True, 0) == HALT_BASE_STALE
    assert make(law=Law(needs_base=False))[0].halt_reason(0, True, 0) == HALT_NONE


def test_a_missing_T_m_falls_back_to_the_newest_good_one_before_it_counted_stale():
    inp, counts, _ = make(tm_lag_ns=0)
    inp.add_time_constants(0, (np.full(7, 0.04), None))
    inp.add_time_constants(TC, None)  # rejected: the observer is alive, the tick gets the one before
    assert inp.pick_T_m(TC)[0][0] == 0.04 and counts["T_m_stale_ticks"] == 1
    assert list(inp.tm) == [TC]  # older ones dropped


PURE = ("arm_mpc_controller.params", "arm_mpc_controller.core", "arm_mpc_controller.lockstep",
        "arm_mpc_controller.messages", "arm_mpc_controller.status")


def test_the_pure_modules_import_without_rclpy():
    code = f"import sys; import {', '.join(PURE)}; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr
