"""The loader's valve stack: two spools (lift, tilt) with the dead zone of Fig. 3.1, orifice flows
(eq. 3.1-3.4 with the Table 4.1 coefficients), and the supply: a fixed-displacement pump, an
open-centre parallel valve with an inlet pressure compensator and a relief valve, and priority
flow sharing (lift first, tilt gets the rest: thesis 4.2).

Sign convention (both sections): spool > 0 connects supply to chamber a and chamber b to tank
(lift: raise; tilt: curl in); spool < 0 connects supply to b and a to tank.
The lift section is the priority branch (see ValveStack.flows).
Pressures in Pa (gauge), flows in m^3/s, positive into the chamber.
"""

from __future__ import annotations

import math

from sim.hydraulics import HydraulicsParams

# Below ~this pressure drop the orifice flow is taken as laminar (linear in dp) so that
# sqrt(dp) has a finite slope at 0; at dp = 10x this the flow differs from sqrt by 0.25 %.
LAMINAR_DP_PA = 1e4


def orifice(k: float, dp: float) -> tuple[float, float]:
    """Regularised q = k sign(dp) sqrt(|dp|) (eq. 3.1-3.2, k = c S) and dq/d(dp).

    q = k dp / (dp^2 + dp_l^2)^(1/4): smooth, odd, exact sqrt for dp >> dp_l, linear near 0."""
    r = dp * dp + LAMINAR_DP_PA * LAMINAR_DP_PA
    r4 = math.sqrt(math.sqrt(r))
    return k * dp / r4, k * (0.5 * dp * dp + LAMINAR_DP_PA * LAMINAR_DP_PA) / (r * r4)


class Spool:
    """Normalised spool position following the solenoid current with a first-order lag, and the
    opening S of Fig. 3.1: zero inside the dead zone (overlap), then linear to full opening at +-1."""

    def __init__(self, hyd: HydraulicsParams) -> None:
        self.tau = hyd.spool_time_constant
        self.dz_lo, self.dz_hi = hyd.dead_zone
        self.u_lo, self.u_hi = hyd.command_range
        self.position = 0.0
        self._h = -1.0
        self._alpha = 0.0

    def clamp(self, command: float) -> float:
        """The command limited to the command range (the driver electronics saturate)."""
        return self.u_lo if command < self.u_lo else (self.u_hi if command > self.u_hi else command)

    def gain(self, h: float) -> float:
        """The fraction of the way to the command the spool moves in h seconds (exact first-order lag)."""
        if h != self._h:
            self._h, self._alpha = h, 1.0 - math.exp(-h / self.tau)
        return self._alpha

    def advance(self, command: float, h: float) -> float:
        """Move the spool over h seconds with the command held."""
        self.position += (self.clamp(command) - self.position) * self.gain(h)
        return self.position

    def opening(self, s: float | None = None) -> float:
        """Signed opening in -1..1 (the S(x_s) of eq. 3.3-3.4) of the spool position s."""
        if s is None:
            s = self.position
        if s > self.dz_hi:
            return (s - self.dz_hi) / (self.u_hi - self.dz_hi)
        if s < self.dz_lo:
            return (s - self.dz_lo) / (self.dz_lo - self.u_lo)
        return 0.0


class ValveStack:
    """Flows of both sections for given openings, chamber pressures and pump flow."""

    def __init__(self, hyd: HydraulicsParams) -> None:
        self.hyd = hyd
        self.c_sa, self.c_bt, self.c_sb, self.c_at = hyd.c_supply_a, hyd.c_b_tank, hyd.c_supply_b, hyd.c_a_tank
        self.pt = hyd.p_tank
        self.margin = hyd.compensator_margin
        self.relief = hyd.p_relief
        # results of the last flows() call, for the truth signals
        self.ps = hyd.p_tank + hyd.compensator_margin
        self.q_bypass = 0.0
        self.q_lift_supply = 0.0
        self.q_tilt_supply = 0.0
        self.tilt_starved = False

    def flows(self, S1: float, S2: float, p1a: float, p1b: float, p2a: float, p2b: float, q_pump: float):
        """(q1a, q1b, q2a, q2b) in m^3/s and their derivatives d q_i / d p_i, as an 8-tuple.

        The inlet compensator holds the supply at the highest load pressure plus the margin,
        capped at relief. The lift section is the priority branch: its own compensator keeps
        the margin across its spool, so it asks for c S sqrt(margin) whatever its load, and it
        is served first; the tilt section gets what is left of the pump flow at the supply
        pressure (thesis 4.2). A load-check valve stops back-flow into the supply."""
        pt, margin = self.pt, self.margin
        pl1, k1 = self._load(S1, p1a, p1b)
        pl2, k2 = self._load(S2, p2a, p2b)
        p_load = pl1 if pl1 > pl2 else pl2
        if p_load < pt:
            p_load = pt
        ps = p_load + margin
        capped = ps > self.relief
        if capped:
            ps = self.relief

        d1 = dd1 = d2 = dd2 = 0.0
        if k1 > 0.0:
            drop = min(margin, ps - pl1)
            if drop > 0.0:
                d1, dd1 = orifice(k1, drop)
                # with the full margin across it the flow does not depend on the load pressure
                dd1 = -dd1 if drop < margin else 0.0
        if k2 > 0.0 and ps > pl2:
            d2, dd2 = orifice(k2, ps - pl2)
            # the section setting the compensator sees a constant drop
            dd2 = -dd2 if (capped or pl2 < p_load) else 0.0

        q1 = d1
        if q1 > q_pump:  # the pump cannot hold the supply: it sinks to what passes q_pump
            q1, dd1 = q_pump, 0.0
            ps = pl1 + (q_pump / k1) ** 2
        q2 = d2
        rest = q_pump - q1
        if q2 > rest:
            q2, dd2 = rest, 0.0
            ps = max(pl1 + (q1 / k1) ** 2 if k1 > 0.0 else pt, pl2 + (q2 / k2) ** 2)
        self.tilt_starved = d2 > 0.0 and q2 < 0.999 * d2
        self.ps = ps
        self.q_lift_supply, self.q_tilt_supply = q1, q2
        self.q_bypass = q_pump - q1 - q2

        q1a, q1b, g1a, g1b = self._chamber_flows(S1, q1, dd1, p1a, p1b)
        q2a, q2b, g2a, g2b = self._chamber_flows(S2, q2, dd2, p2a, p2b)
        return q1a, q1b, q2a, q2b, g1a, g1b, g2a, g2b

    def _load(self, S: float, pa: float, pb: float) -> tuple[float, float]:
        """(load pressure, c S) of a section: its supply-side chamber; (-1, 0) when closed."""
        if S > 0.0:
            return pa, self.c_sa * S
        if S < 0.0:
            return pb, -self.c_sb * S
        return -1.0, 0.0

    def _chamber_flows(self, S: float, q_in: float, g_in: float, pa: float, pb: float):
        """(qa, qb, dqa/dpa, dqb/dpb): the supply flow into one chamber, the other draining to
        tank through its own orifice (which also refills it from the tank if it drops below)."""
        if S > 0.0:
            out, g = orifice(self.c_bt * S, pb - self.pt)
            return q_in, -out, g_in, -g
        if S < 0.0:
            out, g = orifice(-self.c_at * S, pa - self.pt)
            return -out, q_in, -g, g_in
        return 0.0, 0.0, 0.0, 0.0

    @property
    def p_power_beyond(self) -> float:
        """The bypassed flow returns through power beyond to the tank: ppb is tank pressure."""
        return self.pt
