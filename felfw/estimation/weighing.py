"""The weighing features drivers expect from a commercial loader scale (pure, no I/O):
zero/tare with the empty implement, accumulate per load and a total, a target with what
remains, and whether the number on the display can be trusted right now.

Every action takes the estimator's current (estimate, std, valid) and is refused, returning
False, while the estimate is not trusted: a tare or a stored load from an untrusted estimate
would silently corrupt every later figure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class StoredLoad:
    net_kg: float
    std_kg: float


@dataclass
class Weigher:
    target_kg: float | None = None
    tare_kg: float = 0.0
    tare_std_kg: float = 0.0
    loads: list[StoredLoad] = field(default_factory=list)

    def net(self, estimate_kg: float) -> float:
        """The payload after the tare, kg."""
        return estimate_kg - self.tare_kg

    def net_std(self, std_kg: float) -> float:
        return math.hypot(std_kg, self.tare_std_kg)

    def tare(self, estimate_kg: float, std_kg: float, valid: bool) -> bool:
        """Zero the scale on the empty implement (mud in the bucket, a different tine set)."""
        if not valid:
            return False
        self.tare_kg, self.tare_std_kg = float(estimate_kg), float(std_kg)
        return True

    def store(self, estimate_kg: float, std_kg: float, valid: bool) -> bool:
        """Add the current load to the total."""
        if not valid:
            return False
        self.loads.append(StoredLoad(self.net(estimate_kg), self.net_std(std_kg)))
        return True

    def undo_last(self) -> bool:
        if not self.loads:
            return False
        self.loads.pop()
        return True

    def clear(self) -> None:
        """Start a new job: no loads (the tare and target stay)."""
        self.loads.clear()

    @property
    def count(self) -> int:
        return len(self.loads)

    @property
    def total_kg(self) -> float:
        if not self.loads:  # the display asks every tick; most ticks of a job have no stored load yet
            return 0.0
        return float(sum(x.net_kg for x in self.loads))

    @property
    def total_std_kg(self) -> float:
        """Loads are weighed independently, but they share the tare: its error adds up linearly."""
        independent = sum((x.std_kg**2 - self.tare_std_kg**2) for x in self.loads)
        return math.sqrt(max(0.0, independent) + (self.count * self.tare_std_kg) ** 2)

    @property
    def remaining_kg(self) -> float | None:
        """What is left to reach the target (negative: over it); None without a target."""
        return None if self.target_kg is None else self.target_kg - self.total_kg

    def summary(self) -> dict:
        return {
            "tare_kg": round(self.tare_kg, 2),
            "loads": self.count,
            "total_kg": round(self.total_kg, 2),
            "total_std_kg": round(self.total_std_kg, 2),
            "target_kg": self.target_kg,
            "remaining_kg": None if self.remaining_kg is None else round(self.remaining_kg, 2),
        }
