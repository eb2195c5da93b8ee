# A real machine on the cab computer: sensors and valves on SocketCAN can0 (250 kbit/s,
# deploy/can/felfw.dbc), the tractor IMU on /dev/felfw-imu (deploy/udev), the driver's
# joystick straight to the valves, and the systemd watchdog fed from the loop.
#
# Layered by deploy/systemd/felfw-firmware.service after the loader and implement layers and
# before /etc/felfw/machine.yaml (this machine's name, calibration, Zenoh client config).
# Replace `control` by the self-levelling controller once it is registered (felfw config
# validate lists what a layer builds).
machine:
  name: cab

scheduler:
  rate_hz: 100
  realtime:
    priority: 80   # SCHED_FIFO for the loop thread only; the unit's LimitRTPRIO=90 allows it
    cpus: [3]      # inside the unit's CPUAffinity=2 3

bus:
  # A client of the local felfw router (deploy/zenoh): the router's ACL holds only when
  # every process is a client with scouting off. install.sh renders this file.
  mode: client
  listen: []
  connect: ["tcp/127.0.0.1:7447"]
  scouting_multicast: false
  config_file: /etc/felfw/zenoh/firmware.json5

plugins:
  sensors:
    type: can.sensors
    params: {interface: socketcan, channel: can0}
  imu:
    type: imu.xsens
    params: {port: /dev/felfw-imu, baudrate: 115200}
  control:
    type: core.manual
  valves:
    type: can.valves
    params: {interface: socketcan, channel: can0}
  watchdog:
    type: core.sd_notify
    rate_hz: 10     # WatchdogSec=1s in felfw-firmware.service: 10 pings per timeout
