# Cart and pendulum under full-state feedback, series ILC (Spiegel Ch. 4, Table 4.1, eq. 4.48-4.57).
# Control-model parameters are Table 4.1 exactly; noise levels from Sec. 4.4.3.
# SURROGATE (not in the source): the reference and the trial length. The dissertation shows its
# reference only as Fig. 4.2; here it is a smooth minimum-jerk out-and-back move of the pendulum
# tip with leading/trailing zeros of ~ the settling time (extraction A22).
sample_time: 0.016          # [s] Ts of the forward-Euler recursion (4.53-4.54)
gravity: 9.8                # [m/s^2]
control_model:              # Table 4.1
  cart_mass: 0.5            # Mc [kg]
  pendulum_mass: 0.25       # Mp [kg]
  half_length: 0.225        # H [m]
  cart_damping: 10.0        # dc [kg/s]
  pendulum_damping: 0.01    # dp [kg m^2/s]
  gains: [630.0, -5900.0, 5900.0, -3700.0, 4300.0]   # kappa_0..kappa_4 (4.55), kappa_0 [N/m]
process_noise: 3.15e-2      # [N] std of omega_c added to the force (4.48-4.49), truth only
measurement_noise: 5.0e-5   # [m] std of omega_y in the ILC error (4.57), truth only
model_error: 0.05           # default ||e_theta||_2 of the truth parameters (4.58); Ch. 4 sweeps [0, 0.1]
max_angle_deg: 30.0         # guard: |psi| must stay below this (input gain of y'' vanishes at 35.26 deg)
gradient_gamma: 1.1         # gradient ILC step (Sec. 4.4.3)
m_final: 1                  # Picard iterations of the stable inverse (Ch. 4)
reference:                  # SURROGATE, see above
  n_samples: 401            # k = 0..400, 6.4 s
  lead_zeros: 40            # [samples] before the move (pre-actuation of the unstable inverse)
  trail_zeros: 60           # [samples] after the move (settling)
  move_samples: 100         # [samples] per minimum-jerk segment (1.6 s)
  amplitude: 0.3            # [m] tip displacement: noise floor RMS(omega_y)/0.3 = 1.7e-4 < the 5e-4 tolerance; larger
                            # moves make the m_final = 1 inverse too inaccurate for ILILC (0.5 m diverges, m_final = 2 fixes it)
input_limits: [-1.0, 1.0]   # [m] ILC reference adjustment u (4.56)
