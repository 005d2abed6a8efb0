# E-jet printing (Spiegel 2021, Ch. 2). SI units throughout.
# "table": Table 2.1 / Sec. 2.2.3.1 values; "errata": extraction A2/A3; "SURROGATE": not reported
# in the dissertation, chosen here so that one 14.65 ms trial is a plausible subcritical ejection
# of a few pL (see docs/ejet.md). All e-jet code reads its numbers from this one file.

physics:
  r_I0: 15.0e-6          # [m] nozzle outlet inner radius (table)
  r_M: 21.8e-6           # [m] nozzle outer radius = meniscus radius (table)
  L: 0.05                # [m] fluid column height (table)
  h_N: -150.0e-6         # [m] substrate position; Table 2.1 prints +150 um, sign per errata A2
  rho: 1200.0            # [kg/m^3] ink density (table)
  mu: 0.3                # [Pa s] ink dynamic viscosity (table)
  gamma: 0.039           # [N/m] surface tension (table)
  V_l: 525.0             # [V] low (bias) voltage (table)
  epsilon: 8.854e-12     # [F/m] permittivity of air (errata A3)
  g: 9.8                 # [m/s^2] gravity (errata A3)
  c_rI: 7.87             # [-] effective shaft radius coefficient (Sec. 2.2.3.1)
  c_dE: 0.44             # [-] build-up field correction (Sec. 2.2.3.1); 1 in relaxation
  h_eq: -10.0e-6         # [m] SURROGATE low-voltage equilibrium meniscus position
  xi_star: 0.834         # [-] Yarin's critical hyperbola
  C_statvolt: 1.05e-5    # [kg^0.5 m^0.5 / (s V)] volts -> statvolts (eq. 2.39)
  V_star: 1000.0         # [V] maximum non-jetting voltage (Sec. 2.2.2.2)

jetting:                 # data-driven jetting location (eq. 2.23-2.32), all SURROGATE
  V_h: 1150.0            # [V] pulse high voltage the jetting model is identified at (Table 2.2)
  Q_f: 8.0e-12           # [m^3/s] flow at the end of the pulse (8 pL/ms)
  poles_Q: [-4000.0, -6000.0]   # [1/s] continuous poles of the flow model (a_Q1 = sum, a_Q0 = -product)
  G_Q: 1.15e-17          # [m^3/(s V^2)] DC gain -b_Q/a_Q0 (eq. 2.48); retraction flow Q_f + G_Q (V_l^2 - V_h^2) < 0
  tau_h: 4.0e-4          # [s] meniscus time constant -1/a_h0 (eq. 2.47)
  h_final_margin: 1.2    # final value h_N + margin (h* - h_N) at V_l; >= 0.95 h* per eq. 2.45
  delay: 4               # [samples of T_s] input delay d of the meniscus model (eq. 2.28, 2.30)

simulation:
  sample_time: 5.0e-5    # [s] T_s (table); control and measurement rate
  rk4_step: 1.0e-7       # [s] truth RK4 step (Sec. 2.2.2.2)
  duration: 1.465e-2     # [s] one trial = one ejection, t = 0 .. 14.65 ms (Sec. 2.2.3.2): 294 samples, 146 500 RK4 steps
  supply_voltage: [0.0, 2000.0]   # [V] amplifier range; u = V^2 - V_l^2 is saturated to it
  pulse: {V_h: 1150.0, T_p: 2.0e-3}   # nominal DoD pulse (Table 2.2, Fig. 2.8 case)
  volume_noise: 1.0e-19  # [m^3] SURROGATE std of the volume measurement (1e-4 pL; see docs/ejet.md)

learning:
  output: volume         # fluid volume out of the nozzle V(t) = V(0) + int Q (eq. 2.17 in build-up)
  model_error: 0.12      # default relative error of the truth in two parameters (see setup.py)
  error_parameters: [mu, Q_f]   # truth: mu * (1 - e), Q_f * (1 + e)
  newton_step: 0.7       # step length alpha of damped Newton ILC, L = alpha J^-1
  ililc_step: 0.5        # step length of ILILC, L = alpha d g^-1 / d y
  gradient_step: 1.0     # gradient ILC gamma as a fraction of 1 / ||J(u_0)||_2^2
