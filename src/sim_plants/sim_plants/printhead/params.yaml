# Inkjet printhead positioning system, Spiegel (2021) Ch. 5, Table 5.1 and §5.4.
# Plant zero-pole-gain values as printed (MATLAB zpk leading gain, extraction A29), SI units:
# input motor voltage [V], output printhead position [m].
truth:
  sample_time: 0.001                  # [s]
  poles: [[0.88, 0.37], [0.88, -0.37], [1.0, 0.0], [1.0, 0.0], [0.0, 0.0]]   # [re, im]
  zeros: [-5.10, -0.44, 0.16]
  gain: 2.42e-7                       # [m/V]
  lowpass: {a1: -1.65, a2: 0.70, b: 0.027}
control:
  sample_time: 0.002                  # [s]
  poles: [[0.67, 0.61], [0.67, -0.61], [0.99, 0.0], [1.00, 0.0]]
  zeros: [-33.10, -2.21, 0.16]        # -33.10: extraction A26 (printed +33.10 makes the loop unstable)
  zeros_as_printed: [33.10, -2.21, 0.16]
  gain: 2.38e-7                       # [m/V]
  lowpass: {a1: -1.31, a2: 0.50, b: 0.093}
controller:                           # the same for both models (eq. 5.64-5.66)
  kd: 3.0                             # [V s/m]
  kp_low: 40.0                        # [V/m], |e_{k-1}| <= e_switch (location 1)
  kp_high: 160.0                      # [V/m], |e_{k-1}| > e_switch (location 2)
  e_switch: 0.002                     # [m]
noise:
  process_std: 0.03                   # [V] Gaussian white, added at the plant input
  measurement_std: 50.0e-6            # [m] Gaussian white, added at the plant output
  encoder_resolution: 50.0e-6         # [m] the encoder rounds the position to this grid
rate_ratio: 2                         # truth samples per control sample (decimation / ZOH)
# Surrogate reference (the dissertation's Fig. 5.4 has no formula): rest, minimum-jerk move
# out by `stroke`, dwell, minimum-jerk move back, rest. 1999 samples at 1 ms (N = 1998).
reference:
  n_samples: 1999
  lead: 0.20                          # [s] leading zeros (about the closed-loop settling time)
  move: 0.50                          # [s] duration of each minimum-jerk move
  dwell: 0.30                         # [s] hold at the far end
  stroke: 0.25                        # [m] travel on the 0.3 m rail
# Filtered law (5.81)
edge_mask: 35                         # samples zeroed at each end of the lifted ILC output
# Learning gains tuned by the dissertation's rule (largest whole number with monotone NRMSE
# decrease over 9 trials or NRMSE < 5e-4), seed 0, surrogate reference, found by
# `python -m sim_plants.printhead.reproduction` (dissertation: 4255 and 27 V/m).
gradient_gain: 3989                   # gamma of (5.82), dimensionless as in the source
ptype_gain: 28                        # [V/m] P of (5.85)
