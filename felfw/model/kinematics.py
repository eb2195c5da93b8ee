"""Forward kinematics of the loader, eq. 3.13-3.14 (frames of thesis Fig. 3.2, loaders.md)."""

from __future__ import annotations

import math

from felfw.model._ops import ops

HALF_PI = math.pi / 2.0


class LoaderKinematics:
    """Tool reference point E and implement angle from the joint angles (rad)."""

    def __init__(self, h0_m: float, FM_m: float, ME_m: float) -> None:
        self.h0 = h0_m
        self.FM = FM_m
        self.ME = ME_m

    def tool_height(self, theta1, theta2):
        """Height of E above the ground, m (eq. 3.13)."""
        m = ops(theta1, theta2)
        return self.h0 - (self.FM * m.cos(theta1) + self.ME * m.cos(theta1 + theta2))

    def tool_reach(self, theta1, theta2):
        """Forward distance of E from the boom pivot F, m."""
        m = ops(theta1, theta2)
        return self.FM * m.sin(theta1) + self.ME * m.sin(theta1 + theta2)

    @staticmethod
    def gamma(theta1, theta2, pitch=0.0):
        """Implement angle, rad (eq. 3.14): gamma = theta1 + theta2 - 90 deg in the tractor frame;
        with the tractor pitch (nose up > 0) it is the world-frame angle."""
        return theta1 + theta2 - HALF_PI + pitch

    @staticmethod
    def theta2_for_gamma(gamma, theta1, pitch=0.0):
        """The tool angle theta2 (rad) that puts the implement at world angle gamma."""
        return gamma + HALF_PI - theta1 - pitch
