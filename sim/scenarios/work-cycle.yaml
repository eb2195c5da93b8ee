description: The demo's cycle - fill the bucket at the ground (tilt in), lift with ESL, dump at the top (tilt out), curl back, lower with ESL
duration_s: 40
initial: {theta1_deg: 42, gamma_deg: -5}
payload: {steps: [[0, empty], [3.0, full], [21.0, empty]]}
rpm: 2000
driver:
  esl_enable: {steps: [[0, 0], [0.5, 1]]}
  # fill: curl in while driving into the pile; dump: tilt out at the top; then back to level
  joy_tool: {points: [[0, 0], [1.0, 0], [1.2, 1.0], [2.6, 1.0], [2.8, 0], [19.0, 0], [19.2, -1.0], [21.0, -1.0], [21.2, 0],
                      [22.0, 0], [22.2, 1.0], [23.4, 1.0], [23.6, 0]]}
  joy_boom: {points: [[0, 0], [3.5, 0], [4.0, 1.0], [18.0, 1.0], [18.5, 0], [25.0, 0], [25.5, -0.8], [36.0, -0.8], [36.5, 0]]}
