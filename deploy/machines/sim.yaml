# The simulated machine: the standard firmware, with the plant in-process in lockstep with the
# scheduler, playing the driver of its scenario (joystick, ESL switch, rpm, fills and dumps).
# `felfw run --sim` adds this layer.
extends: [firmware]
machine:
  name: sim
plugins:
  plant:
    type: sim.plant
    params: {scenario: work-cycle}
