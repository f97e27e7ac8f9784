# The proposed controller with the implementation-ready choices (docs/controllers.md, "An FO-SMC a robot
# with encoders can run"): the fractional-integral surface (no measured signal differentiated more than
# once), Oustaloup's band-limited operator, sigma-modification, and no adaptation while a wheel saturates.
# The structural choices are fixed here; every gain is the shared `gains` node (one set for every setting).
# With encoders the velocity comes from the default estimator (kalman, conf/estimator).
_target_: nhmr_exp.model.controllers.fosmc_rbf.FOSMCRBF
alpha: ${gains.alpha}
surface: integral
definition: oustaloup
oustaloup: ${gains.oustaloup}
lam2: ${gains.lam2}
ramp_s: ${gains.ramp_s}
memory_s: null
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
adaptation: sigma
kappa_w: ${gains.bounded.kappa_w}
kappa_phi: ${gains.bounded.kappa_phi}
sigma_w: ${gains.bounded.sigma_w}
sigma_phi: ${gains.bounded.sigma_phi}
w_max: ${gains.bounded.w_max}
phi_max: ${gains.bounded.phi_max}
deadzone: ${gains.bounded.deadzone}
antiwindup: freeze
display:                   # how the report shows this controller (checked, never passed to the class)
  label: 'Proposed, implementable (integral surface, Oustaloup, anti-windup)'  # Markdown tables and figure legends
  label_tex: 'Proposed, implementable'  # table1.tex
  short_tex: 'Prop.-hw'      # narrow TeX tables
  order: 3.5                 # rows and legends sort by it
  color: '#CC79A7'           # #rrggbb (Okabe-Ito palette); absent: the next free colour
  linestyle: [0, [6, 2]]     # matplotlib line style (grayscale-safe with the marker)
  marker: 'v'                # matplotlib marker
