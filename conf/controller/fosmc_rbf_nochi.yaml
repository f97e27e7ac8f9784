# The proposed controller with the adaptive compensator off (chi = 0, no phi_hat): the paper's "Delta = 0" row.
_target_: nhmr_exp.model.controllers.fosmc_rbf_nochi.FOSMCRBFNoChi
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
  label: 'Proposed, Δ = 0 (χ = 0)'  # Markdown tables and figure legends
  label_tex: 'Proposed, $\Delta = 0$ ($\chi = 0$)'  # table1.tex
  short_tex: 'Prop., $\Delta{=}0$'  # narrow TeX tables
  order: 2                   # rows and legends sort by it
  color: '#009E73'           # #rrggbb (Okabe-Ito palette); absent: the next free colour
  linestyle: '--'            # matplotlib line style (grayscale-safe with the marker)
  marker: '^'                # matplotlib marker
