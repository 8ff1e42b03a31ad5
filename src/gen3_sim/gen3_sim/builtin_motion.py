"""A parameterised 6-DoF sinusoidal motion of the ``usv`` frame (pure), for running the sim without a player.

Each DoF (surge x, sway y, heave z in world; roll, pitch, yaw as Z-Y-X Euler angles) is
``A sin(2π t / T + φ)``. Pose, body velocity and body acceleration are the exact derivatives of that one
signal, so the :class:`~gen3_sim.dynamics.BaseState` is self-consistent (tests check it by finite differences).
"""
from __future__ import annotations

import numpy as np

from usv_arm_common.base_samples import BaseState
from usv_arm_common.rotations import euler_rates_to_body, rpy_matrix

DOF_NAMES = ("x", "y", "z", "roll", "pitch", "yaw")


class SinusoidalBaseMotion:
    def __init__(self, amplitudes=(0.0,) * 6, periods=(1.0,) * 6, phases=(0.0,) * 6, offset=(0.0,) * 6):
        """amplitudes: [m, m, m, rad, rad, rad]; periods [s] (> 0); phases [rad]; offset: mean value of each DoF."""
        self.A = np.asarray(amplitudes, dtype=float).reshape(6)
        T = np.asarray(periods, dtype=float).reshape(6)
        if np.any(T <= 0) or not np.all(np.isfinite(T)):
            raise ValueError(f"builtin motion periods must be finite and > 0, got {list(T)}")
        self.w = 2.0 * np.pi / T
        self.phi = np.asarray(phases, dtype=float).reshape(6)
        self.offset = np.asarray(offset, dtype=float).reshape(6)

    def dof(self, t: float):
        """Values, first and second time derivatives of the 6 DoF at t."""
        arg = self.w * t + self.phi
        s, c = np.sin(arg), np.cos(arg)
        return self.offset + self.A * s, self.A * self.w * c, -self.A * self.w**2 * s

    def state(self, t: float) -> BaseState:
        x, dx, ddx = self.dof(t)
        R = rpy_matrix(x[3:])
        w, dw = euler_rates_to_body(x[3:], dx[3:], ddx[3:])
        return BaseState(p=x[:3].copy(), R=R, v_body=R.T @ dx[:3], w_body=w, a_body=R.T @ ddx[:3], dw_body=dw)
