"""`imu.xsens` (phase READ): the tractor IMU on RS232 (thesis 6.1.2), through the pyserial reader.

Outputs pitch and roll (rad) from the IMU's Euler angles or quaternion (Z-Y-X convention, less
the mounting offsets), the rate of turn imu_wx..imu_wz (rad/s) and the acceleration imu_ax..imu_az
(m/s^2) in the sensor frame. A message is fresh for `timeout_s` after its last byte arrived (host
monotonic clock: the IMU is a real-time device even when the scheduler is stepped); after that every
output is invalidated and `imu.timeout` raised. A port that fails raises `imu.serial`.
"""

from __future__ import annotations

import math
import time

from pydantic import Field

from felfw.drivers.serial_imu import SerialImuReader
from felfw.drivers.xsens import MTDataLayout, OrientationMode
from felfw.plugin import Phase, Plugin, PluginParams
from felfw.ports import Out

VECTOR_OUTPUTS = (("rate_of_turn", ("imu_wx", "imu_wy", "imu_wz"), "rad/s"),
                  ("acceleration", ("imu_ax", "imu_ay", "imu_az"), "m/s^2"))


class XsensImu(Plugin):
    class Params(PluginParams):
        port: str = Field("/dev/ttyUSB0", description="serial device of the IMU")
        baudrate: int = Field(115200, gt=0, description="bit/s")
        timeout_s: float = Field(0.05, gt=0, le=5, description="a message older than this is stale [s]")
        sensor_y_left: bool = Field(True, description="the IMU is mounted x forward, y left, z up (Xsens's frame); "
                                    "false: y right (z down)")
        pitch_offset_deg: float = Field(0.0, ge=-30, le=30, description="mounting pitch, nose up > 0, subtracted [deg]")
        roll_offset_deg: float = Field(0.0, ge=-30, le=30, description="mounting roll, subtracted [deg]")
        mtdata_orientation: OrientationMode = Field(OrientationMode.EULER, description="legacy MTData layout")
        mtdata_calibrated: bool = Field(True, description="legacy MTData carries acc, gyr, mag")
        mtdata_temperature: bool = Field(False, description="legacy MTData starts with the temperature")
        mtdata_counter: bool = Field(True, description="legacy MTData ends with the sample counter")

    phase = Phase.READ

    pitch = Out("rad", description="tractor pitch from the IMU")
    roll = Out("rad", description="tractor roll from the IMU")

    def ports(self):
        out = dict(super().ports())
        for _, names, unit in VECTOR_OUTPUTS:
            out.update({n: Out(unit, description="IMU, sensor frame") for n in names})
        return out

    def configure(self):
        p = self.params
        self.vectors = [(attr, [self.io[n] for n in names]) for attr, names, _ in VECTOR_OUTPUTS]
        self.all = [self.pitch, self.roll] + [sig for _, sigs in self.vectors for sig in sigs]
        layout = MTDataLayout(p.mtdata_temperature, p.mtdata_calibrated, p.mtdata_orientation, p.mtdata_counter)
        self.reader = SerialImuReader(p.port, p.baudrate, layout)
        self.last_seq = 0
        self.stale_ticks = 0

    def activate(self):
        self.activated_s = time.monotonic()
        self.reader.start()
        for sig in self.all:
            sig.invalidate(self.ctx.faults.t)

    def update(self, t, dt):
        p = self.params
        error = self.reader.error
        if error:
            self.ctx.fault("imu.serial", error)
        else:
            self.ctx.clear_fault("imu.serial")
        got = self.reader.latest()
        now = time.monotonic()
        if got is None or now - got.received_s > p.timeout_s:
            self.stale_ticks += 1
            for sig in self.all:
                if sig.valid:
                    sig.invalidate(t)
            if got is not None or now - self.activated_s > p.timeout_s:  # stale, or none since activation
                self.ctx.fault("imu.timeout", f"no IMU message on {p.port} for more than {p.timeout_s:g} s")
            return
        self.ctx.clear_fault("imu.timeout")
        if got.seq == self.last_seq:
            return  # nothing new this tick: the last values stand, still within their timeout
        self.last_seq = got.seq
        s = got.sample
        rp = s.roll_pitch()
        if rp is not None:
            self.roll.set(rp[0] - math.radians(p.roll_offset_deg), t)
            # felfw's pitch is nose up > 0 (it rotates the loader like theta1). About a y axis
            # pointing left a positive Z-Y-X pitch dips the nose, so that mounting flips the sign.
            pitch = -rp[1] if p.sensor_y_left else rp[1]
            self.pitch.set(pitch - math.radians(p.pitch_offset_deg), t)
        for attr, sigs in self.vectors:
            vec = getattr(s, attr)
            if vec is not None:
                for sig, v in zip(sigs, vec):
                    sig.set(float(v), t)

    def deactivate(self):
        for sig in self.all:
            sig.invalidate(self.ctx.faults.t)

    def report(self):
        out = self.reader.summary()
        out["stale_ticks"] = self.stale_ticks
        return out

    def close(self):
        reader = getattr(self, "reader", None)  # absent when configure failed before it
        if reader is not None:
            reader.stop()
