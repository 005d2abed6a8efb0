# Linear axis: DC motor + ball screw + load, G(s) = K / (s (tau s + 1)(s / wb + 1)), closed by a
# proportional position loop kp; the learner adds feedforward to the loop's position command.
#   K kp = 60 1/s, tau = 0.02 s (mechanical), wb = 628 rad/s (100 Hz amplifier bandwidth):
#   P(s) = kp G / (1 + kp G) = 1.884e6 / (s^3 + 678 s^2 + 31400 s + 1.884e6)
name: axis3
sample_time: 0.001              # [s], 1 kHz servo rate
model:                          # what the learner knows
  type: transfer_function
  domain: continuous            # zero-order hold at sample_time
  num: [1.884e6]
  den: [1.0, 678.0, 31400.0, 1.884e6]
  delay: 1                      # one sample of computation / transport delay
input_limits: [-0.2, 0.2]       # position command range [m]
rate_limit: 0.001               # [m per sample] = 1 m/s
reference:
  min_jerk: {stroke: 0.1, samples: 500, dwell: 300, lead: 50}   # 0.1 m in 0.5 s, then 0.3 s at rest
truth:                          # the simulated axis: amplifier bandwidth 80 Hz instead of 100 Hz
  model:
    type: transfer_function
    domain: continuous
    num: [1.509e6]
    den: [1.0, 553.0, 25150.0, 1.509e6]
    delay: 1
  noise_std: 1.0e-6             # encoder noise [m]
units: {input: m, output: m}
