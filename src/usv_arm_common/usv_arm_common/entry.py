"""The console entry points of every node: SIGINT and SIGTERM are recorded from the script's first line on.

A node's module imports rclpy, Pinocchio and OSQP (a second or more); a Ctrl-C (or the experiment's SIGINT)
then would raise KeyboardInterrupt inside a C++ extension's import or call, and the process aborted ("terminate
called after throwing an instance of 'pybind11::error_already_set'"). Here the signal is only noted; the node's
`run_node` (usv_arm_common.node_utils) sees the note once the imports are done and stops in one line with exit 0.
"""
from __future__ import annotations

import importlib
import signal

PENDING: list[int] = []  # signals received, shared with node_utils.run_node


def _note(signum, _frame):
    PENDING.append(signum)


def guarded(module: str, function: str):
    """Install the noting handlers, then import ``module`` and return ``module.function()``."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _note)
    return getattr(importlib.import_module(module), function)()


__all__ = ["PENDING", "guarded"]
