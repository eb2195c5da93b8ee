# The standard firmware: what every loader runs, whatever feeds its sensors. A machine layer
# starts from it with `extends: [firmware]` and adds the sensor source (CAN drivers on the cab
# computer, the plant in simulation) and its calibration.
plugins:
  flow_limit:             # the driver's boom lever to the lift section, reduced when the pump
    type: safety.flow_limit #   cannot feed lift and self-levelling at once (thesis 4.2, issue 8)
    fallback: manual
  manual:                 # the plain boom lever, started if flow_limit fails
    type: core.manual
    enabled: false
    params: {sections: [boom]}
  gamma:                  # implement world angle, eq. 3.14, with the tractor's pitch
    type: esl.gamma
    params: {frame: world}
  esl:                    # self-levelling on the tilt section (thesis ch. 4, Paper B)
    type: esl.controller
    params: {controller: proposed}
  watchdog:               # sensor watchdogs and safe states (issue 8)
    type: safety.watchdog
