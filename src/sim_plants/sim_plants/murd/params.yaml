# mu-RD (microscale robotic deposition) X/Y/Z axes: DOCUMENTED SURROGATE.
# Bristow & Alleyne give no transfer functions, controllers, friction or sample time (extraction §0, §6).
# Each axis: a unit-mass closed loop  x'' = wn^2 (r + u - x) - 2 zeta wn x' - f(x')  (the ILC signal u is
# added to the reference, so the control model is T_cl(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2), ZOH),
# Stribeck/Coulomb/viscous friction f (acceleration, m/s^2) with stiction, an unmodelled lightly damped
# mode between the loop and the measured position (Tustin, no extra delay), encoder quantisation and
# small non-repeating noise. wn and the Coulomb level were calibrated so that the no-ILC errors on the
# default path match Table 1 row 1 (X max 117 um, RMS 63.62 um; Y max 69 um, RMS 48.73 um) within 10 %.
sample_time: 0.001            # [s] T (extraction recommendation, not in the paper)
model_error: 0.05             # default relative error of the truth wn against the control model

path:                         # 3-D woodpile lattice: layer 0 raster along X, layer 1 along Y, Z step between
  lines: 6                    # raster lines per layer
  spacing: 6.0e-4             # [m] line spacing; square side = (lines - 1) * spacing = 3 mm
  layers: 2
  layer_height: 3.0e-4        # [m] Z step between layers
  speed: 1.0e-2               # [m/s] cruise speed of every move
  accel_time: 0.06            # [s] cosine-blended acceleration / deceleration ramp
  pause: 0.03                 # [s] stop at every corner
  lead_in: 0.05               # [s] at rest before the first move and after the last

axes:
  x:
    wn_hz: 23.0               # [Hz] closed-loop natural frequency (calibrated)
    zeta: 0.7
    coulomb: 0.30             # [m/s^2] Coulomb friction (acceleration per unit mass; calibrated)
    static: 0.345             # [m/s^2] stiction / Stribeck peak (1.15 x Coulomb)
    stribeck_velocity: 5.0e-4 # [m/s]
    viscous: 2.0              # [1/s] unmodelled viscous coefficient
    mode_hz: 120.0            # [Hz] unmodelled mode between loop and encoder
    mode_zeta: 0.12
    quantum: 1.0e-6           # [m] encoder resolution (paper: 1 um)
    noise: 2.0e-7             # [m] std of non-repeating position noise
    input_limit: 5.0e-3       # [m] |u| saturation
  y:
    wn_hz: 70.0               # stiffer loop, friction-dominated error (calibrated)
    zeta: 0.7
    coulomb: 7.0
    static: 8.05
    stribeck_velocity: 5.0e-4
    viscous: 2.0
    mode_hz: 200.0
    mode_zeta: 0.12
    quantum: 1.0e-6
    noise: 2.0e-7
    input_limit: 5.0e-3
  z:
    wn_hz: 15.0               # ballscrew axis
    zeta: 0.8
    coulomb: 0.20
    static: 0.30
    stribeck_velocity: 5.0e-4
    viscous: 2.0
    mode_hz: 90.0
    mode_zeta: 0.1
    quantum: 1.0e-7           # [m] encoder resolution (paper: 0.1 um)
    noise: 2.0e-8
    input_limit: 5.0e-3

laws:                         # defaults of the learning laws (PD gains and adaptation are not in the paper)
  kp: 0.5                     # l_e(0) = kp + kd, l_e(1) = -kd (eq. 8)
  kd: 2.0
  omega0_hz: 5.0              # initial low bandwidth
  omega_min_hz: 5.0
  omega_max_hz: 150.0
  dwell: 15                   # paper: n_bar = 15
  level_fraction: 0.003       # c = fraction of max W of the first adapted error
  sten_half_width: 40         # N_S [samples]
  smoothing_time: 0.02        # [s] std of L(q)
  pseudo_half_width: null     # null = literal WVD
  certificate: null           # auto: eigenvalue (eq. 10) for causal Q, none for non-causal
  weight_error: 1.0           # norm-optimal q_e, r, s
  weight_input: 0.0
  weight_change: 0.1
  norm_optimal_q_hz: 40.0     # fixed non-causal Gaussian robustness Q of norm-optimal ILC [Hz]
