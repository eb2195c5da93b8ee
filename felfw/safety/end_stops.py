"""End-stop protection for a valve command that an automatic function computes (issue 8): ESL
must never drive the tilt cylinder into its stop. No I/O.

Near a stop the opening beyond the dead zone is scaled down linearly: full authority farther
than clearance + margin from the stop, none at clearance, so the flow (proportional to the
opening in a compensated section) and with it the joint speed fall to zero before the stop.
The distance is the smaller of two measurements when both exist: the joint angle against its
range, and the cylinder extension against its stroke (through the lever arm of h2), so an
angle sensor reading a few degrees off does not let the cylinder reach its stop.

With a creep opening c > 0 (the lift's soft end stop, felfw.safety.soft_end_stop) the ramp
leaves c of the opening at the stop instead of none: o' = c + (o - c) s for an opening o > c
beyond the dead zone's edge, s the scale above; an opening within c passes. c = 0 is the plain
scaling of the opening.
"""

from __future__ import annotations

import math

from felfw.model.geometry import CylinderGeometry


class EndStopGuard:
    """One joint driven by one valve section; + command moves the joint towards `angle_hi`.

    dead_zone: (bl, br) normalised current; margin, clearance in rad; creep: normalised opening
    beyond the dead zone left at the stop (0: none).
    """

    def __init__(self, cylinder: CylinderGeometry, dead_zone: tuple[float, float], margin: float,
                 clearance: float, command_raises_angle: bool = True, creep: float = 0.0) -> None:
        if not margin > 0 or not clearance >= 0:
            raise ValueError(f"end-stop guard: margin {margin!r} rad must be > 0, clearance {clearance!r} rad >= 0")
        if not 0.0 <= creep < 1.0:
            raise ValueError(f"end-stop guard: creep {creep!r} must be in [0, 1)")
        if 2.0 * (margin + clearance) >= cylinder.angle_max - cylinder.angle_min:
            raise ValueError("end-stop guard: margin and clearance leave no free range of the joint")
        self.cyl = cylinder
        self.bl, self.br = float(dead_zone[0]), float(dead_zone[1])
        self.margin, self.clearance, self.creep = float(margin), float(clearance), float(creep)
        self.sense = 1.0 if command_raises_angle else -1.0
        # the cylinder position at each end of the joint range
        self._x_at = {a: float(cylinder.position(a)) for a in (cylinder.angle_min, cylinder.angle_max)}
        self.scale = 1.0  # the last scale applied (1 = free)

    def distance(self, angle: float, towards_hi: bool, position: float | None = None) -> float:
        """Distance (rad) from the stop the joint moves towards; the cylinder position (m) too when measured."""
        stop = self.cyl.angle_max if towards_hi else self.cyl.angle_min
        d = (stop - angle) if towards_hi else (angle - stop)
        # ESL's tick asks this with x2 measured: the clamps as the conditionals that are them (NaN,
        # ties), no builtin call each: not -inf < x < inf is not isfinite(x), `b if b < a else a` min(a, b)
        if position is not None and -math.inf < position < math.inf:
            lever = abs(self.cyl.lever(angle))
            if lever > 0.0:
                by_stroke = abs(self._x_at[stop] - position) / lever
                d = by_stroke if by_stroke < d else d
        return d

    def limit(self, command: float, angle: float, position: float | None = None) -> float:
        """The command with its opening scaled down near the stop it drives towards."""
        if command == 0.0:
            self.scale = 1.0
            return command
        return self.ramp(command, self.distance(angle, (command > 0.0) == (self.sense > 0.0), position))

    def ramp(self, command: float, d: float) -> float:
        """The command (not 0) with its opening ramped for the distance d (rad, distance()) to the
        stop it drives towards: s = clip((d - clearance) / margin, 0, 1), o' = c + (o - c) s."""
        s = (d - self.clearance) / self.margin  # clipped to 0..1 (max, then min, as conditionals)
        s = s if s > 0.0 else 0.0
        s = s if s < 1.0 else 1.0
        self.scale = s
        if s >= 1.0:
            return command
        edge = self.br if command > 0.0 else -self.bl
        opening = abs(command) - edge
        creep = self.creep
        if opening <= creep:
            return command
        return math.copysign(edge + creep + (opening - creep) * s, command)


__all__ = ["EndStopGuard"]
