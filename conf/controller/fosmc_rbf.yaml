# Proposed RBF-network fractional-order SMC (eq. 7, 15-17, 19, 20); every gain comes from the shared `gains` node.
_target_: nhmr_exp.model.controllers.fosmc_rbf.FOSMCRBF
alpha: ${gains.alpha}
definition: ${gains.definition}
ramp_s: ${gains.ramp_s}
memory_s: ${gains.memory_s}
surface: ${gains.surface}
lam2: ${gains.lam2}
oustaloup: ${gains.oustaloup}
lam: ${gains.lam}
k1: ${gains.k1}
k2: ${gains.k2}
switching: ${gains.switching}
boundary_layer: ${gains.boundary_layer}
rbf: ${gains.rbf}
gamma_phi: ${gains.compensator.gamma_phi}
phi0: ${gains.compensator.phi0}
delta0: ${gains.compensator.delta0}
beta: ${gains.compensator.beta}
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
  label: 'Proposed (RBF FO-SMC)'  # Markdown tables and figure legends
  label_tex: 'Proposed (RBF FO-SMC)'  # table1.tex
  short_tex: 'Proposed'      # narrow TeX tables
  order: 3                   # rows and legends sort by it
  color: '#0072B2'           # #rrggbb (Okabe-Ito palette); absent: the next free colour
  linestyle: '-'             # matplotlib line style (grayscale-safe with the marker)
  marker: 'o'                # matplotlib marker
