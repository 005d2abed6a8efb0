# Spiegel Table 4.2 (Sec. 4.4.3): cart-pendulum Monte Carlo at the dissertation's size,
# 20 bins x 50 truth models on ||e_theta||_2 in [0, 0.1], 50 trials from u_0 = 0, ILILC and gradient ILC,
# convergence when NRMSE < 5e-4 from some trial on. 2000 tasks; docs/study.md has the numbers and wall time.
# Run: ./ilc study examples/studies/table_4_2.yaml -o table_4_2.csv --plot table_4_2.png
name: table-4.2
plant: cart-pendulum
laws:
  ililc: {m_final: 1}       # stable inversion with one Picard iteration (Ch. 4)
  gradient: {gamma: 1.1}
trials: 50
tolerance: 5.0e-4
model_error:
  range: [0.0, 0.1]
  bins: 20
  models_per_bin: 50
seeds: [0]
