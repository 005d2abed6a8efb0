# A small cart-pendulum study (a minute on 2 cores): 2 bins x 3 truth models, 10 trials, ILILC vs gradient ILC.
# Run: ./ilc study examples/studies/small.yaml -o small.csv
name: small
plant: cart-pendulum
laws:
  ililc: {}                 # Picard stable inverse, m_final = 1 (Ch. 4)
  gradient: {gamma: 1.1}    # gradient step of Sec. 4.4.3
trials: 10
tolerance: 5.0e-4           # NRMSE convergence threshold (Sec. 4.4.3)
model_error:
  range: [0.0, 0.1]         # ||e_theta||_2 of the truth parameters (eq. 4.58)
  bins: 2
  models_per_bin: 3
seeds: [0]
