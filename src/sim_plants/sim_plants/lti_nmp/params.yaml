# LTI non-minimum-phase counter-example of Spiegel Appendix A, eq. A.3-A.4 (exact).
# SURROGATE (not in the source): the reference. App. A reuses Fig. 4.2 (only a figure); here it
# is the cart-pendulum surrogate move (minimum-jerk out-and-back), and no noise is added (the
# appendix mentions none).
A: [[-0.3, -0.79, 0.53], [0.0, 0.5, 1.0], [0.0, -0.36, 0.5]]
B: [0.0, 0.0, 1.34]
C: [0.7, 1.1, -0.74]
gain_factor: 0.5            # L = 0.5 (C B)^-1 (A.4)
gamma1: 1.0                 # (A.2): Wang [15] uses (1, 0), Saab [14] (1, -1)
gamma0: 0.0
model_error: 0.0            # default relative error of the truth B against the model
gradient_gamma: 0.1         # gradient ILC step (not in App. A); < 2 / ||J||_2^2 = 0.142 (||J||_2 = 3.75)
reference:                  # SURROGATE, see above
  n_samples: 401
  lead_zeros: 40
  trail_zeros: 60
  move_samples: 100
  amplitude: 1.0            # [output units]
input_limits: [-1.0e6, 1.0e6]
