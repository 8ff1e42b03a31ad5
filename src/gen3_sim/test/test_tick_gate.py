"""lockstep.TickGate alone (no ROS): what a sim tick waits for, re-sends, timeouts, forward tokens, late messages."""
import os
import subprocess
import sys

import numpy as np

from gen3_sim.lockstep import GO, RESEND, WAIT, TickGate

TC = 10_000_000


class Wall:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def make(iface="joint_velocity", builtin_base=False, wait_for_command=True):
    wall, warnings = Wall(), []
    counts = {k: 0 for k in ("lockstep_waits", "base_waits", "interface_waits", "lockstep_timeouts",
                             "base_wait_timeouts", "interface_wait_timeouts", "resends", "commands_late_ignored",
                             "interface_late_ignored", "forward_commands_unmatched")}
    gate = TickGate(iface, wait_for_command=wait_for_command, builtin_base=builtin_base, tc_ns=TC, resend_s=0.2,
                    input_timeout_s=5.0, startup_timeout_s=60.0, counts=counts,
                    warn=lambda kind, text: warnings.append(kind), wall=wall)
    return gate, counts, wall, warnings


def test_a_tick_needs_its_command_and_the_base_up_to_the_next_tick():
    gate, *_ = make()
    v = np.full(7, 0.1)
    assert gate.ready(0, None) == (False, True, False)
    gate.add_command(0, v, v, t_ns=0)
    assert gate.ready(0, TC - 1) == (True, True, False)
    assert gate.ready(0, TC) == (True, True, True)
    assert make(builtin_base=True)[0].ready(0, None)[2]  # the builtin motion needs no samples
    assert make(wait_for_command=False)[0].ready(0, TC)[0]  # free-running: no command awaited
    gate.add_command(TC, v, v, t_ns=0)
    gate.add_command(3 * TC, v, v, t_ns=0)
    assert gate.take_command(TC) is v and list(gate.cmd_buf) == [3 * TC]  # tick 0's dropped with it


def test_waiting_resends_then_gives_up_and_does_not_wait_for_the_absent_input_again():
    gate, counts, wall, warnings = make()
    ready = gate.ready(0, None)
    assert gate.wait(0, ready, first=False) == WAIT and counts["lockstep_waits"] == 1
    wall.t += 0.2
    assert gate.wait(0, ready, first=False) == RESEND and counts["resends"] == 1
    assert gate.wait(0, ready, first=False) == WAIT and counts["lockstep_waits"] == 1  # once per tick
    wall.t += 4.8
    assert gate.wait(0, ready, first=False) == GO and warnings == ["timeout"]
    assert counts["lockstep_timeouts"] == 1 and counts["base_wait_timeouts"] == 1
    assert gate.absent == {"cmd": True, "base": True, "iface": False}
    gate.progressed()
    assert gate.ready(TC, None) == (True, True, True)


def test_before_the_first_command_the_start_up_timeout_applies():
    gate, counts, wall, _ = make()
    wall.t += 30.0
    assert gate.wait(0, gate.ready(0, TC), first=True) == RESEND
    wall.t += 30.0
    assert gate.wait(0, gate.ready(0, TC), first=True) == GO and gate.absent["cmd"]
    assert counts["base_waits"] == 0


def test_a_forward_array_is_matched_to_its_tick_s_token_and_the_ones_before_it_are_unmatched():
    gate, counts, *_ = make("forward_velocity")
    u0, u1 = np.full(7, 0.1), np.full(7, 0.2)
    gate.add_command(TC, u1, u1, t_ns=TC)
    assert not gate.interface_ready(TC, True)
    gate.add_forward(u0)  # a resend's duplicate of the tick before
    gate.add_forward(u1)
    assert gate.interface_ready(TC, True)
    assert gate.take_forward(TC) is u1 and counts["forward_commands_unmatched"] == 1 and gate.fwd_queue == []
    gate.add_forward(u0)
    assert gate.take_forward(2 * TC) is u0  # no token (given up on): the newest, as on arrival


def test_interface_messages_backwards_duplicate_and_late():
    gate, counts, _, warnings = make("twist")
    assert gate.add_message("twist", TC, "a", t_ns=TC) is None and gate.interface_ready(TC, True)
    assert gate.add_message("twist", TC, "again", t_ns=TC) is None and gate.iface_buf[TC] == "a"
    assert "backwards" in gate.add_message("twist", 0, "b", t_ns=TC)
    assert gate.add_message("twist", 2 * TC, "c", t_ns=3 * TC) is None and counts["interface_late_ignored"] == 1
    assert warnings == ["late"] and gate.take_message(TC) == "a" and gate.take_message(3 * TC) is None
    assert gate.iface_buf == {}


PURE = ("gen3_sim.params", "gen3_sim.core", "gen3_sim.lockstep", "gen3_sim.messages")


def test_the_pure_modules_import_without_rclpy():
    code = f"import sys; import {', '.join(PURE)}; assert 'rclpy' not in sys.modules, 'rclpy imported'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})
    assert r.returncode == 0, r.stderr
