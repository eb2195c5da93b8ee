# Generated from ../shared/reference/loaders.json (implements.bucket-200); units are in every key's suffix.
implement:
  name: bucket-200
  description: 2.0 m earth/grain bucket
  ME_m: 0.9
  mass_kg: 320
  MX2_m: 0.55
  MY2_m: 0.15
  ZZ2_kgm2: 90
  max_payload_kg: 1200
  payload_cog_m:
  - 0.75
  - 0.25
