# A stable, non-minimum-phase plant: a right-half-plane zero at s = +10 rad/s,
#   P(s) = 2 (1 - s/10) / ((s/5 + 1)(s/40 + 1)) = (-40 s + 400) / (s^2 + 45 s + 200),
# e.g. the tip angle of a flexible link driven at its hub (the tip first moves the wrong way).
# Its ZOH equivalent has a zero outside the unit circle: plain inversion is unstable, ILILC /
# stable inversion is what converges (see the model check).
name: nmp
sample_time: 0.01               # [s]
model:
  type: transfer_function
  domain: continuous
  num: [-40.0, 400.0]
  den: [1.0, 45.0, 200.0]
input_limits: [-5.0, 5.0]       # [V]
reference:
  file: ref.csv                 # t [s], r [rad]; relative to this file
truth:
  model:                        # 10 % more gain and the zero at 12 rad/s: 2.2 (1 - s/12) / (same poles)
    type: transfer_function
    domain: continuous
    num: [-36.666667, 440.0]
    den: [1.0, 45.0, 200.0]
  noise_std: 1.0e-4             # [rad]
units: {input: V, output: rad}
