# First-order lag y(k+1) = a y(k) + b u(k) + w(k), measured with noise v(k).
# A teaching plant for tests and the quick demo; not taken from a source document.
sample_time: 0.001        # [s]
n_samples: 200            # samples per trial
a: 0.9                    # pole
b: 0.1                    # input gain (DC gain b / (1 - a) = 1)
truth_gain_error: 0.1     # default relative error of the truth b against the control model
measurement_noise: 1.0e-4 # [output units] std of v
input_limits: [-5.0, 5.0] # [input units]
ptype_gain: 0.9           # P-type gain: |1 - gain*q*G(q)| < 1 on the unit circle (monotone in frequency)
