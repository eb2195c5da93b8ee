description: Lowering at 800 rpm, the driver raises the engine to 2000 rpm at 6 s - flow limitation and recovery
duration_s: 14
initial: {theta1_deg: 125, gamma_deg: 0}
payload: empty
rpm: {steps: [[0, 800], [6.0, 2000]]}
driver:
  esl_enable: {steps: [[0, 0], [0.5, 1]]}
  joy_boom: {points: [[0, 0], [1.0, 0], [1.5, -0.8], [12.0, -0.8], [12.5, 0]]}
  joy_tool: 0
