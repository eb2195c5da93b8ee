# The simulated machine: the plant runs in-process in lockstep with the scheduler and plays the
# driver of its scenario (joystick, ESL switch, engine rpm, fills and dumps). Added by --sim.
machine:
  name: sim
plugins:
  plant:
    type: sim.plant
    params: {scenario: work-cycle}
  manual:
    type: core.manual
    params: {sections: [boom, tool]}
