# Generated from ../shared/reference/loaders.json (loaders.RL-60); units are in every key's suffix.
# This layer holds only what the loader model sets.
loader:
  model: RL-60
  description: compact front-end loader for a 60-90 hp tractor; the variant that proves
    a loader swap is a config change
  rated_payload_kg: 900
  h0_m: 1.95
  FM_m: 2.25
  boom_angle_range_deg:
  - 42
  - 128
  tool_angle_range_deg:
  - -38
  - 78
  boom:
    mass_kg: 390
    MX1_m: 1.05
    MY1_m: 0.1
    ZZ1_kgm2: 170
  lift_cylinder:
    count: 2
    bore_m: 0.07
    rod_m: 0.04
    rA_m: 0.65
    rB_m: 0.95
    delta_deg: 6
    dead_volume_per_chamber_m3: 0.0005
  tilt_cylinder:
    count: 2
    bore_m: 0.063
    rod_m: 0.035
    rC_m: 0.8
    rD_m: 0.36
    delta_deg: 100
    dead_volume_per_chamber_m3: 0.0003
