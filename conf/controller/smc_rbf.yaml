# Stand-in for the paper's existing controller [32] (ours): RBF SMC on the integer-order surface S = eta_dot + lam eta, no chi.
_target_: nhmr_exp.model.controllers.smc_rbf.SMCRBF
lam: ${gains.lam}
k1: ${gains.k1}
k2: ${gains.k2}
switching: ${gains.switching}
boundary_layer: ${gains.boundary_layer}
rbf: ${gains.rbf}
adaptation: ${gains.adaptation}
kappa_w: ${gains.bounded.kappa_w}
kappa_phi: ${gains.bounded.kappa_phi}
sigma_w: ${gains.bounded.sigma_w}
sigma_phi: ${gains.bounded.sigma_phi}
w_max: ${gains.bounded.w_max}
phi_max: ${gains.bounded.phi_max}
deadzone: ${gains.bounded.deadzone}
antiwindup: ${gains.antiwindup}
display:                   # how the report shows this controller (checked, never passed to the class)
  label: 'Stand-in for [32] (integer-order RBF SMC)'  # Markdown tables and figure legends
  label_tex: 'Stand-in for [32] (integer-order RBF SMC)'  # table1.tex
  short_tex: '[32]$^{\ast}$'  # narrow TeX tables
  order: 1                   # rows and legends sort by it
  color: '#D55E00'           # #rrggbb (Okabe-Ito palette); absent: the next free colour
  linestyle: ':'             # matplotlib line style (grayscale-safe with the marker)
  marker: 's'                # matplotlib marker
