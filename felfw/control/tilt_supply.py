"""The tilt section's speed per unit opening at the measured pressures (thesis eq. 3.1-3.4). No I/O.

ESL's valve map (felfw.control.valve.TiltValveMap) turns a tilt rate into an opening with one
speed per unit opening per direction, from the tuning's operating points. On the loaders here
only the lift section has its own compensator (loaders.md: the priority branch); the tilt
sees the supply pressure the highest load sets, so its flow per opening is
c_in sqrt(ps - p_in) (3.1 / 3.3), not c_in sqrt(margin):

- lifting a full load high, the lift sets ps near relief while the tilt tilts out into a
  chamber at a few bar: sqrt(ps - p_in) is ~3x sqrt(margin) and so is the tilt loop's gain;
- curling a full bucket while lowering, the tilt's own load pressure nears relief, the
  compensator can raise ps no further and the drop across the tilt, with it its speed, falls.

When the load pulls the tilt (its filling chamber near tank, cavitating), the meter-out
orifice sets the speed: c_out sqrt(p_out - pt) (3.2 / 3.4). The measured speeds are
low-passed (the pressures carry the valve's own transients) and kept within a band of the
nominal, so a bad transducer cannot scale the loop without bound.

By default only the tilt-out speed (lifting) is scaled. Scaling tilt-in too (lowering) made
the lowering peaks worse on a 5-machine fleet (RL-80 and RL-60, 2026-12-24: e.g. RL-60 machine
1 lower-fast full 2.27 -> 3.30 deg): near relief the drop falls below the margin, the map asks
for more opening than the stalled tilt can use, and the law's effective gain swings with the
pressure as it recovers. And the scale is only raised above 1 by default (band (1, 3)): below the
tuning's speed the robust design of felfw.control.tuning already covers the tilt (its bounds
span the domain's operating points), and a lower speed would make ESL's command saturate at
standstill, where nothing needs more authority (tests/esl/test_closed_loop.py).
"""

from __future__ import annotations

import math

from felfw.control.operating_point import ValveStack

CAVITATING_PA = 3e5  # a filling chamber within this of tank: the meter-out side sets the speed


class TiltSupplySpeed:
    def __init__(self, stack: ValveStack, area_a: float, area_b: float, nominal: tuple[float, float], dt: float,
                 tau_s: float = 0.1, band: tuple[float, float] = (1.0, 3.0), tilt_in: bool = False) -> None:
        """stack: the hydraulics in SI with the dealer's tilt flow gains (ValveStack.tilt_calibrated);
        area_a, area_b: the tilt group's chamber areas (m^2; a fills tilting in); nominal: the
        valve map's (tilt in, tilt out) speeds at full opening (m/s) that the scales multiply;
        dt: tick (s); tau_s: low-pass of the measured speeds (s); band: the scale kept within
        (lo, hi) x nominal; tilt_in: scale the tilt-in speed too (off: see below)."""
        if not (area_a > 0 and area_b > 0):
            raise ValueError("tilt chamber areas must be > 0 m^2")
        if not 0 < band[0] <= 1.0 <= band[1]:
            raise ValueError(f"tilt supply scale band {band!r}: expected 0 < lo <= 1 <= hi")
        self.stack = stack
        self.area_a, self.area_b = float(area_a), float(area_b)
        self.alpha = min(1.0, float(dt) / float(tau_s))
        self.band = (float(band[0]), float(band[1]))
        self.tilt_in = bool(tilt_in)
        if not (nominal[0] > 0 and nominal[1] > 0):
            raise ValueError(f"nominal tilt speeds {nominal!r}: expected > 0 m/s")
        self.nominal_in, self.nominal_out = float(nominal[0]), float(nominal[1])
        self.reset()

    def reset(self) -> None:
        self.scale_in = self.scale_out = 1.0

    def _speed(self, c_in: float, a_in: float, p_in: float, c_out: float, a_out: float, p_out: float, ps: float) -> float:
        """m/s at full opening: meter-in across ps - p_in, or meter-out when the filling side cavitates."""
        # max() spelled as conditionals, the same value (felfw.control.valve)
        pt = self.stack.tank_pressure
        drop = ps - p_in
        meter_in = c_in * math.sqrt(drop if drop > 0.0 else 0.0) / a_in
        if p_in < pt + CAVITATING_PA:
            drop = p_out - pt
            meter_out = c_out * math.sqrt(drop if drop > 0.0 else 0.0) / a_out
            return meter_out if meter_out > meter_in else meter_in
        return meter_in

    def update(self, ps: float, p2a: float, p2b: float) -> tuple[float, float]:
        """Measured ps, p2a, p2b (Pa): the (tilt in, tilt out) scale of the nominal speed per opening.
        Without tilt_in the tilt-in scale is not followed at all (it stays 1: nothing reads it)."""
        st = self.stack
        lo, hi = self.band
        alpha = self.alpha
        if self.tilt_in:
            v_in = self._speed(st.supply_to_a, self.area_a, p2a, st.b_to_tank, self.area_b, p2b, ps)  # a fills, b drains
            r = v_in / self.nominal_in  # the target scale, kept within the band (clamps as in felfw.control.valve)
            r = r if r > lo else lo
            self.scale_in += alpha * ((r if r < hi else hi) - self.scale_in)
        v_out = self._speed(st.supply_to_b, self.area_b, p2b, st.a_to_tank, self.area_a, p2a, ps)  # b fills, a drains
        r = v_out / self.nominal_out
        r = r if r > lo else lo
        self.scale_out += alpha * ((r if r < hi else hi) - self.scale_out)
        return self.scale_in, self.scale_out


__all__ = ["TiltSupplySpeed"]
