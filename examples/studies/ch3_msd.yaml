# Spiegel Ch. 3 convergence-probability sweep (Sec. 3.3): Newton ILC (NILC) on the mass-spring-damper
# with truth models perturbed by ||e_theta||_2 up to 0.15 (eq. 3.24-3.25); dissertation: 100 % converge.
# Tolerance 0.005 on NRMSE, as tests/test_msd.py. Run: ./ilc study examples/studies/ch3_msd.yaml -o ch3.csv
name: ch3-msd
plant: msd
laws: [newton]
trials: 20
tolerance: 5.0e-3
model_error: {range: [0.0, 0.15], bins: 3, models_per_bin: 10}
seeds: [0]
