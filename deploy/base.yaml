# felfw base layer: what every machine shares. Later layers (loader, implement, machine)
# hold only their differences. Units are in every key's suffix; SI inside the firmware.
machine:
  name: demo            # the {machine} chunk of every Zenoh key

scheduler:
  rate_hz: 100          # base rate; every plugin's rate must divide it
  stats_period_s: 1.0   # how often execution-time statistics are published
  realtime:
    priority: null      # SCHED_FIFO priority 1..99, or null for the default policy
    cpus: null          # CPU affinity, e.g. [3], or null

bus:
  enabled: true
  mode: peer                    # peer | client
  listen: ["tcp/127.0.0.1:7447"]
  connect: []
  scouting_multicast: false
  config_file: null             # an external Zenoh JSON5 config replaces the above
  decimation: {}                # per-signal publication divider, e.g. {p1a: 10}

# Tractor-side supply and the loader's valve stack (../shared/reference/loaders.json).
hydraulics:
  orifice_coefficients_m3_per_s_sqrtPa:
    supply_to_a: 3.9e-07
    b_to_tank: 2.9e-07
    supply_to_b: 5.6e-07
    a_to_tank: 4.8e-07
  bulk_modulus_Pa: 1.7e9
  tank_pressure_bar: 2.0
  relief_pressure_bar: 190.0
  inlet_compensator_margin_bar: 14.0
  pump_displacement_cm3_per_rev: 28.6
  engine_rpm_range: [800, 2200]
  spool_time_constant_s: 0.04
  dead_zone_normalised_current: [-0.27, 0.22]
  command_range_normalised_current: [-1.0, 1.0]

sensors:
  boom_angle: {rate_hz: 100, resolution_deg: 0.01, noise_std_deg: 0.03}
  tool_angle: {rate_hz: 100, resolution_deg: 0.01, noise_std_deg: 0.03}
  cylinder_pressures: {rate_hz: 100, range_bar: [0, 400], accuracy_bar: 4.0, noise_std_bar: 0.5}
  supply_pressures: {rate_hz: 100, range_bar: [0, 400], accuracy_bar: 1.5, noise_std_bar: 0.3}
  cylinder_extensions: {rate_hz: 100, resolution_m: 0.0005}
  tractor_imu: {rate_hz: 100}
  joystick: {rate_hz: 50}
  engine_rpm: {rate_hz: 10}

# The machine's own calibration (written by `felfw calibrate`); zero until calibrated.
calibration:
  theta1_offset_deg: 0.0
  theta2_offset_deg: 0.0
  x1_gain: 1.0
  x1_offset_m: 0.0
  x2_gain: 1.0
  x2_offset_m: 0.0

plugins: {}
