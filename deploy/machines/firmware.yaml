# The standard firmware: what every loader runs, whatever feeds its sensors. A machine layer
# starts from it with `extends: [firmware]` and adds the sensor source (CAN drivers on the cab
# computer, the plant in simulation) and its calibration.
plugins:
  manual:                 # the driver's boom lever to the lift section
    type: core.manual
    params: {sections: [boom]}
  gamma:                  # implement world angle, eq. 3.14, with the tractor's pitch
    type: esl.gamma
    params: {frame: world}
  esl:                    # self-levelling on the tilt section (thesis ch. 4, Paper B)
    type: esl.controller
    params: {controller: proposed}
  watchdog:               # sensor watchdogs and safe states (issue 8)
    type: safety.watchdog
