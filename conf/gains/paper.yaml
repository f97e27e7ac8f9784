# Gains shared by every controller variant (the paper gives none: all values are ours, see docs/paper-notes.md).
alpha: 0.5                 # fractional order, in (0, 1): the surface uses D^{alpha+1} (fractional variants only)
surface: paper             # sliding surface: paper (eq. 7, D^{alpha+1} eta; default) | integral (eta_dot + lam eta + lam2 D^{alpha-1} eta)
definition: ramped         # the fractional operators: ramped (default) | caputo | gl (the paper's plain GL) | oustaloup (band-limited; integral surface only)
ramp_s: 0.5                # [s] fade-in time of `ramped`
memory_s: null             # [s] short-memory window of the GL sums; null = full memory
oustaloup:                 # band-limited operator (definition=oustaloup): Oustaloup's approximation of s^gamma
  w_b: 0.01                # [rad/s] lower edge of the band, 0 < w_b < w_h
  w_h: 100.0               # [rad/s] upper edge; above 2 / control period it is clamped (WARNING); 100 = 2 / 20 ms
  order: 5                 # N >= 1: 2N + 1 zeros and poles
lam: [2.0, 2.0]            # [1/s] lambda = diag(l1, l2) > 0 of eq. (7)
lam2: [1.0, 1.0]           # [1/s^(2-alpha)] lambda2 = diag > 0 of the integral surface (unused by `paper`; docs/controllers.md: why 1)
k1: [50.0, 50.0]           # K1 = diag > 0 of eq. (17) [N, N m per unit S]
k2: [0.5, 0.5]             # K2 = diag >= 0 of eq. (17) [N, N m]: switching gain
switching: sign            # sign (paper) | sat | tanh
boundary_layer: 0.05       # width phi of sat/tanh, in units of S
rbf:
  kind: line               # centres: line (N points on the diagonal from low to high) | grid | explicit
  n_nodes: 7               # N
  low: -1.5
  high: 1.5
  width: 2.0               # sigma of eq. (12)
  gain: 50.0               # gamma_w of Lambda_w = gamma_w I in eq. (19)
  input_scale:             # each input family is divided by its scale before the Gaussians
    eta: 1.0
    eta_dot: 1.0
    frac1: 1.0
    frac2: 10.0            # D^{alpha+2} eta is ~100x larger than eta in the paper scenario
compensator:               # proposed controller only (eq. 15, 16, 20)
  gamma_phi: [5.0, 5.0, 5.0, 5.0]  # Lambda_phi = diag >= 0 of eq. (20)
  phi0: [0.0, 0.0, 0.0, 0.0]       # phi_hat(0) >= 0
  delta0: 1.0                      # delta(0) > 0 of eq. (16)
  beta: 0.2                        # [1/s] delta_dot = -beta delta
adaptation: paper          # update of W_hat (19), phi_hat (20) and chi (16): paper (as printed, unbounded) | emod | sigma | projection | deadzone
antiwindup: none           # none | freeze: no adaptation at an instant whose command saturates a wheel (conditional integration)
bounded:                   # parameters of the bounded laws (gains.adaptation; ours, reasons in docs/controllers.md)
  kappa_w: 0.03            # kappa > 0 of emod on W_hat [1 / (N or N m)]: at rest ||W_hat||_F <= ||xi|| / kappa_w
  kappa_phi: 0.3           # kappa > 0 of emod on phi_hat [1 / units of phi_hat]: at rest phi_hat_i <= H_i / kappa_phi
  sigma_w: 1.0e-3          # sigma > 0 of sigma on W_hat [units of ||S||]; needs sim.dt * rbf.gain * sigma_w < 2
  sigma_phi: 0.05          # sigma > 0 of sigma on phi_hat [units of ||S||]; needs sim.dt * max(gamma_phi) * sigma_phi < 2
  w_max: 14.0              # W_max > 0 of projection, deadzone: ||W_hat||_F <= W_max [N, N m]; 2x the largest ||W_hat|| (7.0) of the paper law over 20 s
  phi_max: [1.0, 1.0, 1.0, 1.0]  # upper bounds > 0 of phi_hat (projection, deadzone): mu_hat <= 3 + ||nu||
  deadzone: 0.05           # eps > 0 [units of S] of deadzone: boundary layer of chi, dead zone of W_hat and phi_hat (docs/controllers.md: how chosen)
ctc:                       # computed-torque baseline (controller=ctc_pd; ours): eta_ddot + kd eta_dot + kp eta = 0 on the nominal model
  kp: [25.0, 25.0]         # [1/s^2] Kp = diag > 0
  kd: [10.0, 10.0]         # [1/s] Kd = diag > 0 (kd = 2 sqrt(kp): critically damped)
fl:                        # Fierro & Lewis 1998 baseline (controller=fierro_lewis; ours, docs/controllers.md): two-layer net tuning
  gain_w: 1000.0           # F = gain_w I > 0: learning rate of the output weights W_hat
  gain_v: 10.0             # G = gain_v I > 0: learning rate of the input weights V_hat
  kappa: 0.1               # e-modification gain >= 0
