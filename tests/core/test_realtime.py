"""The wall clock: absolute deadlines, real-time options that degrade gracefully."""

import json

import yaml

from .conftest import felfw


def test_realtime_priority_and_affinity_never_stop_the_loop(tmp_path):
    # SCHED_FIFO may or may not be permitted here: either it applies, or one warning line says why not
    layer = tmp_path / "rt.yaml"
    layer.write_text(yaml.safe_dump({
        "bus": {"enabled": False},
        "scheduler": {"realtime": {"priority": 10, "cpus": [0]}},
        "plugins": {"joy": {"type": "core.constant", "params": {"signal": "joy_boom", "value": 0.1}},
                    "manual": {"type": "core.manual", "params": {"sections": ["boom"]}}}}))
    proc = felfw("run", "--config", layer, "--duration", "1.5", "--json", timeout=60)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["clock"] == "wall"
    assert report["ticks"] + report["skipped_ticks"] == 150  # skipped ticks are counted, never bunched
    assert 0.8 <= report["realtime_factor"] <= 1.2
    warnings = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(warnings) <= 2 and all("not applied" in w for w in warnings), proc.stderr
    # the report says under which policy the timings were taken: what applied, or why not
    rt = report["realtime"]
    assert (rt["policy"], rt["priority"]) == ("SCHED_FIFO", 10) or rt["priority_refused"], rt
    assert rt["cpus"] == [0] or rt["cpus_refused"], rt
    assert len(warnings) == ("priority_refused" in rt) + ("cpus_refused" in rt)


def test_wall_clock_skips_missed_ticks_instead_of_bunching():
    import time

    from felfw.clock import WallClock

    clock = WallClock(0.01)
    clock.start()
    k, late = clock.wait_tick(0)
    assert k == 0 and late < 0.01
    time.sleep(0.055)  # a 55 ms stall: ticks 1..5 are gone
    k, late = clock.wait_tick(1)
    assert k >= 5 and late < 0.01
    k2, _ = clock.wait_tick(k + 1)
    assert k2 == k + 1


class _Prefetcher:
    """A driver whose between_ticks() prepares what its next update() uses (as a CAN bus's frames)."""

    @staticmethod
    def make():
        from felfw.plugin import Phase, Plugin, PluginParams
        from felfw.ports import Out

        class Prefetcher(Plugin):
            class Params(PluginParams):
                fail_after: int = -1

            phase = Phase.READ
            o = Out("1")

            def configure(self):
                self.prepared = self.calls = 0
                self.per_tick = []
                self.prepared_for = []  # (t given to between_ticks, t of the update that followed)

            def between_ticks(self, t):
                self.calls += 1
                if self.calls == self.params.fail_after:
                    self.updates_at_failure = len(self.per_tick)
                    raise RuntimeError("bus gone")
                self.prepared += 1
                self.prepared_t = t

            def update(self, t, dt):
                self.per_tick.append(self.prepared)  # what was prepared since the last tick
                if self.prepared:
                    self.prepared_for.append((self.prepared_t, t))
                self.prepared = 0
                self.o.set(float(len(self.per_tick)), t)

        return Prefetcher


def _prefetch_scheduler(fail_after: int = -1):
    from felfw.config import load_config
    from felfw.registry import register_type
    from felfw.scheduler import Scheduler

    register_type("test.prefetch", _Prefetcher.make())
    cfg = load_config(overrides={"bus": {"enabled": False}, "scheduler": {"rate_hz": 100.0},
                                 "plugins": {"drv": {"type": "test.prefetch", "params": {"fail_after": fail_after}}}})
    sched = Scheduler(cfg)
    sched.start()
    return sched


def test_between_ticks_runs_once_before_each_wall_clock_tick_and_never_stepped():
    from felfw.clock import WallClock

    sched = _prefetch_scheduler()
    try:
        sched.run(30, WallClock(sched.period))
        drv = sched.slots["drv"].plugin
        ran = len(drv.per_tick)
        assert ran + sched.skipped == 30
        # tick 0 starts at the clock's start (nothing to wait for); a later tick has its driver's
        # work done just before it, once (not when a VM stall used up the wait: at most half here)
        assert drv.per_tick[0] == 0 and set(drv.per_tick) <= {0, 1}
        assert sum(drv.per_tick) >= (ran - 1) // 2 and sched.between_ticks_stats.count == drv.calls
        # it was given the time of the tick it ran before (a CAN driver keys what it took by it)
        assert drv.prepared_for and all(given == t for given, t in drv.prepared_for)
    finally:
        sched.stop()
    stepped = _prefetch_scheduler()
    try:
        stepped.run(30)
        assert stepped.slots["drv"].plugin.calls == 0  # a stepped run never waits: the same work every run
    finally:
        stepped.stop()


def test_a_between_ticks_that_raises_fails_its_plugin_like_update():
    from felfw.clock import WallClock

    sched = _prefetch_scheduler(fail_after=5)
    try:
        sched.run(20, WallClock(sched.period))
        slot = sched.slots["drv"]
        assert slot.failed and not slot.active
        assert not sched.signals["o"].valid
        assert [f["code"] for f in sched.faults.raised()] == ["plugin.exception"]
        # it stopped at the failure: not one update after it (how many ticks came before the
        # fifth look depends on how often the VM left the loop time to look)
        assert slot.plugin.updates_at_failure >= 4 and len(slot.plugin.per_tick) == slot.plugin.updates_at_failure
    finally:
        sched.stop()


def test_on_the_wall_clock_garbage_is_collected_after_the_ticks_never_inside_one():
    """Reference cycles made in the ticks are collected (after them, timed apart); inside a tick
    automatic collection is off; afterwards, and all through a stepped run, it is on again."""
    import gc
    import weakref

    from felfw.clock import WallClock
    from felfw.config import load_config
    from felfw.plugin import Phase, Plugin
    from felfw.registry import register_type
    from felfw.scheduler import Scheduler

    class Node:
        pass

    class CycleMaker(Plugin):
        phase = Phase.UPDATE

        def configure(self):
            self.first = None
            self.gc_on = []

        def update(self, t, dt):
            self.gc_on.append(gc.isenabled())
            for _ in range(300):  # 300 cycles a tick: a generation-0 collection every ~2 ticks
                a, b = Node(), Node()
                a.other, b.other = b, a
                if self.first is None:
                    self.first = weakref.ref(a)

    register_type("test.cycles", CycleMaker)
    cfg = load_config(overrides={"bus": {"enabled": False}, "plugins": {"cycles": {"type": "test.cycles"}}})
    assert gc.isenabled()
    for wall in (True, False):
        sched = Scheduler(cfg)
        sched.start()
        try:
            sched.run(40, WallClock(sched.period) if wall else None)
            maker = sched.slots["cycles"].plugin
            assert gc.isenabled()
            if wall:
                assert not any(maker.gc_on) and sched.gc_stats.count >= 5
                assert maker.first() is None  # the first tick's cycle was collected
            else:
                assert all(maker.gc_on) and sched.gc_stats.count == 0
        finally:
            sched.stop()
