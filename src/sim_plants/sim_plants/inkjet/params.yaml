# Inkjet channel of Khalate et al. (seed 000), eq. (2)-(7), and the documented surrogates.
# Units: input u = piezo voltage [V], output y = meniscus velocity [m/s] (extraction 1.1).
preset: khalate2012
sample_time: 0.25e-6          # [s] Ts, 4 MHz
channel:                      # eq. (2): H = g (q^2+b1 q+b2)/(q^2+a1 q+a2) * (q+b3)/(q^2+a3 q+a4)
  b1: -3.4465
  b2: 2.4575
  b3: -0.57462
  a1: -1.9538                 # printed -1.954 in eq. (5); -1.9538 used everywhere (extraction A2)
  a2: 0.96960
  a3: -1.9102
  a4: 0.97322
  g: 1.1820e-3
# Table of Sec. II: relative perturbations [Delta1, Delta2] of (a1, a2), eq. (5)-(6)
vertices:
  - [0.008103, 0.013928]
  - [0.004031, 0.010927]
  - [-0.000342, -0.003206]
  - [-0.005813, -0.009097]
# Vertex generator rule (inferred, extraction 1.4): mode 1 with wn x {0.92, 1.08}, zeta x {0.6, 1.2}
vertex_rule:
  frequency_factors: [0.92, 1.08]
  damping_factors: [0.6, 1.2]
# Surrogate reference y_ref (the paper's y_ref of [7] is not available), extraction 4.2 "surrogate C":
# response of the nominal channel to a 20 V trapezoid, kept for 12 us, then windowed exp(-(k-48)/4).
surrogate_reference:
  ramp_up: [5.0, 10.0, 15.0, 20.0]    # [V]
  dwell_samples: 24
  dwell_voltage: 20.0                 # [V]
  ramp_down: [15.0, 10.0, 5.0, 0.0]   # [V]
  horizon: 400                        # [samples] K of the response
  window_start: 48                    # [samples] k_j (12 us)
  window_tau: 4.0                     # [samples] decay constant of the window
  order: 8                            # n_R of the ERA realisation
  hankel_size: 120                    # ERA Hankel rows = columns
design:
  pulse_length: 800           # [samples] default length of rational pulses (200 us)
  fir_length: 48              # [samples] default FIR pulse length (12 us)
  grid_points: 101            # masked grid per axis for the worst case
# Inkjet plant setup (sim_plants registry "inkjet"): one trial = one actuation pulse, from rest
setup:
  n_samples: 800              # [samples] trial length (200 us): the default rational pulse length
  truth_vertex: 0             # truth channel at Delta = truth_model_error * Delta_(v+1) (0: printed Delta_1)
  truth_model_error: 1.0      # default blend from nominal (0) to that vertex (1)
  measurement_noise: 1.0e-3   # [m/s] std of the meniscus-velocity measurement (surrogate)
  input_limits: [-400.0, 400.0]  # [V] (surrogate; the paper has no voltage bounds)
  laws:                       # defaults of --option
    weight_error: 1.0         # norm-optimal q_e [1/(m/s)^2]
    weight_input: 0.0         # norm-optimal r [1/V^2]
    weight_change: 1.0e-1     # norm-optimal s [1/V^2] (1e-3 diverges after 3 trials with the truth at Delta_1)
# DoD-frequency simulation
dod:
  drops: 12                   # pulses per train
  sweep: [5.0e3, 40.0e3, 36]  # [Hz] default sweep start, stop, count
