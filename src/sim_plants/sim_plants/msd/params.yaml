# Piecewise cubic-spring mass-spring-damper of Spiegel Ch. 3 (eq. 3.16-3.24), exact except where noted.
# The source gives no units; the parameters are dimensionless as printed (3.22-3.23).
nominal:                      # theta_hat = [m, rho0, rho1, nu, kappa0, kappa1] (3.22-3.23)
  mass: 1.0
  rho0: 1.0
  rho1: 1.0
  damping: 1.0
  kappa0: 4.0                 # stiffness for y > 0 (extension, stiffer)
  kappa1: 1.0                 # stiffness for y <= 0 (compression, softer)
model_sample_time: 0.01       # [s] forward-Euler control model (3.19)
truth_sample_time: 0.001      # [s] RK4 truth step (Sec. 3.3.1); input held (ZOH) over 10 steps (A10)
n_samples: 951                # k = 0..950 (9.5 s), lifted length 949
damping_as_printed: false     # (3.19) as printed has -nu/Ts y(k+1); false uses forward Euler -nu/Ts (y(k+1)-y(k)) (A9)
model_error: 0.1              # default ||e_theta||_2 of the truth (3.24); 0 -> the forward-Euler model is the truth
newton_solver: triangular     # forward substitution (same maths as the inverse of 3.15, O(N^2))
gradient_gamma: 0.01          # gradient ILC step (not in Ch. 3); < 2 / ||J(0)||_2^2 = 0.0175
input_limits: [-1.0e3, 1.0e3]
