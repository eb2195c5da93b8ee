# Generated from ../shared/reference/loaders.json (loaders.RL-80); units are in every key's suffix.
# This layer holds only what the loader model sets.
loader:
  model: RL-80
  description: mid-size front-end loader for a 90-130 hp tractor; the reference machine
  rated_payload_kg: 1200
  h0_m: 2.2
  FM_m: 2.6
  boom_angle_range_deg:
  - 40
  - 130
  tool_angle_range_deg:
  - -40
  - 80
  boom:
    mass_kg: 520
    MX1_m: 1.25
    MY1_m: 0.12
    ZZ1_kgm2: 300
  lift_cylinder:
    count: 2
    bore_m: 0.08
    rod_m: 0.045
    rA_m: 0.75
    rB_m: 1.1
    delta_deg: 5
    dead_volume_per_chamber_m3: 0.0006
  tilt_cylinder:
    count: 2
    bore_m: 0.07
    rod_m: 0.04
    rC_m: 0.9
    rD_m: 0.4
    delta_deg: 100
    dead_volume_per_chamber_m3: 0.0004
