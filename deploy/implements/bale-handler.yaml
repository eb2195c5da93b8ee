# Generated from ../shared/reference/loaders.json (implements.bale-handler); units are in every key's suffix.
implement:
  name: bale-handler
  description: round-bale handler
  ME_m: 0.95
  mass_kg: 260
  MX2_m: 0.45
  MY2_m: 0.2
  ZZ2_kgm2: 60
  max_payload_kg: 800
  payload_cog_m:
  - 0.85
  - 0.3
