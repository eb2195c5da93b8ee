"""End-position damping of the lift (issue 14): the boom slows down over the last few degrees
before its end stops instead of hitting them at full speed. No I/O.

A boom that reaches its upper stop at full speed stops within milliseconds; the tool, carried on
the tilt cylinder's oil spring, swings on through the stop's shock (RL-60 + pallet-fork, full
fork, lift-fast: 9.8 deg/s into the stop at 128 deg, the fork's rate -38..+27 deg/s for 0.1 s,
the levelling peak of the fleet). Electro-hydraulic lift valves damp the end positions in the
firmware; this is that ramp on the lift command u1 (normalised current, + raises the boom):

    o = |u1| - e                                   opening beyond the dead zone's edge e
    s = clip(d / band, 0, 1)                       d: distance (rad) to the stop u1 drives towards
    o' = o_c + (o - o_c) s     if o > o_c          o_c: the creep opening (never below it)

In a pressure-compensated section the flow, and so the boom's speed, is proportional to the
opening (eq. 3.1 at the compensator's margin), so inside the band the boom approaches the stop
as v = v0 d / band (a first-order approach with the time constant band / v0) until it creeps
in at v0 o_c / o: it still reaches the stop (an angle sensor a few tenths off cannot leave it
short), only slowly. The ramp acts only towards the stop the command drives to, only lowers
|u1| and never changes its sign: moving away from a stop, or a command within the creep
opening, passes untouched, and neutral stays neutral.
"""

from __future__ import annotations

import math

from felfw.model.geometry import CylinderGeometry
from felfw.safety.end_stops import EndStopGuard


class SoftEndStop:
    """The lift section's command slowed near the boom's end stops: ramped by an EndStopGuard
    with the creep and no clearance (the lift may reach its stop, slowly), where the boom's
    angle is known.

    cylinder: the lift cylinder group (its angle range is the boom's, rad); dead_zone: (bl, br)
    normalised current; band: rad over which the opening falls; creep: normalised opening beyond
    the dead zone left at the stop.
    """

    def __init__(self, cylinder: CylinderGeometry, dead_zone: tuple[float, float], band: float, creep: float) -> None:
        # the stops' distances (angle and, when measured, cylinder stroke), the dead zone and the
        # ramp as ESL's end-stop guard has them: one piece for both
        self.guard = EndStopGuard(cylinder, dead_zone, band, 0.0, creep=creep)
        self.band = float(band)
        # angles this far inside both stops are farther than the band from either, with room for
        # the rounding of distance() / band: the ramp is 1 there whatever the command (no position)
        room = self.band * (1.0 + 1e-9)
        self._free = (cylinder.angle_min + room, cylinder.angle_max - room)

    @property
    def scale(self) -> float:
        """The last ramp value (1 = free)."""
        return self.guard.scale

    def limit(self, command: float, angle: float | None, position: float | None = None) -> float:
        """The command with its opening ramped down near the stop it drives towards. An unknown
        angle (None / NaN), or one farther past the stop than the band (no boom stands there: the
        angle sensor's fault, which the watchdog reports), leaves it as it is: the soft stop does
        not know where the boom is then, and a bad sensor is no reason to slow the driver's lift
        to a creep."""
        g = self.guard
        g.scale = 1.0
        if command == 0.0 or angle is None or not -math.inf < angle < math.inf:  # not isfinite(angle), no call
            return command
        if position is None and self._free[0] < angle < self._free[1]:
            return command  # the common case, far from both stops: s = 1
        d = g.distance(angle, command > 0.0, position)
        if d < -self.band:  # farther past the stop than the band: a faulty sensor's reading, not the boom's
            return command
        return g.ramp(command, d)


__all__ = ["SoftEndStop"]
