description: Full lowering at 800 rpm, ESL engaged - the lift section takes the whole pump and the tilt section starves (thesis 4.2)
duration_s: 12
initial: {theta1_deg: 120, gamma_deg: 0}
payload: empty
rpm: 800
driver:
  esl_enable: {steps: [[0, 0], [0.5, 1]]}
  joy_boom: {points: [[0, 0], [1.0, 0], [1.5, -1.0], [10.0, -1.0], [10.5, 0]]}
  joy_tool: 0
