# Generates one scenario per sensor fault: fault-<sensor>-<kind> for every sensor below and every
# kind (offset, gain, delay, dropout, stuck, out-of-range, noisy). Each is the base scenario with
# that fault starting at start_s. Magnitudes are per unit of the sensor (offset and the extra
# noise std in that unit, gain relative, delay and dropout length in seconds).
base: lift-medium
start_s: 5.0
sensors: {theta1: deg, theta2: deg, p1a: bar, p1b: bar, p2a: bar, p2b: bar, ps: bar, ppb: bar, x1: m, x2: m,
          pitch: deg, roll: deg, rpm: rpm}
magnitudes:
  deg: {offset: 2.0, gain: 0.05, delay_s: 0.1, dropout_s: 0.5, noisy: 1.0}
  bar: {offset: 10.0, gain: 0.05, delay_s: 0.1, dropout_s: 0.5, noisy: 80.0}
  m: {offset: 0.01, gain: 0.05, delay_s: 0.1, dropout_s: 0.5, noisy: 0.01}
  rpm: {offset: 300.0, gain: 0.1, delay_s: 0.5, dropout_s: 2.0, noisy: 200.0}
