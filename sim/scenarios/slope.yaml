description: Medium lift while the tractor drives onto an 8 deg slope (3 deg side tilt) - the world-frame ESL must use the IMU pitch
duration_s: 24
initial: {theta1_deg: 45, gamma_deg: 0}
payload: half
rpm: 2000
ground:
  pitch_deg: {points: [[0, 0], [3.0, 0], [6.0, 8.0]]}
  roll_deg: {points: [[0, 0], [3.0, 0], [6.0, 3.0]]}
driver:
  esl_enable: {steps: [[0, 0], [0.5, 1]]}
  joy_boom: {points: [[0, 0], [1.0, 0], [1.5, 0.65], [20.0, 0.65], [20.5, 0]]}
  joy_tool: 0
