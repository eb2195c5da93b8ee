# Generated from ../shared/reference/loaders.json (implements.pallet-fork); units are in every key's suffix.
implement:
  name: pallet-fork
  description: pallet fork, 1.2 m tines
  ME_m: 1.1
  mass_kg: 210
  MX2_m: 0.35
  MY2_m: 0.1
  ZZ2_kgm2: 40
  max_payload_kg: 1000
  payload_cog_m:
  - 0.9
  - 0.35
