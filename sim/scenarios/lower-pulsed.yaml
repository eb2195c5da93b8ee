description: Aggressive pulsed lowering (thesis 4.1, the driver's disturbance), full command in 0.5 s bursts, ESL engaged
duration_s: 12
initial: {theta1_deg: 120, gamma_deg: 0}
payload: empty
rpm: 2000
driver:
  esl_enable: {steps: [[0, 0], [0.5, 1]]}
  joy_boom: {pulses: {start_s: 1.0, period_s: 1.0, width_s: 0.5, amplitude: -1.0, count: 8}}
  joy_tool: 0
