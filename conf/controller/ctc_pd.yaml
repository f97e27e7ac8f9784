# Baseline (ours): computed torque with the nominal robot model (no mismatch, no payload change) plus PD on eta.
_target_: nhmr_exp.model.controllers.ctc_pd.CTCPD
kp: ${gains.ctc.kp}
kd: ${gains.ctc.kd}
lam: ${gains.lam}
