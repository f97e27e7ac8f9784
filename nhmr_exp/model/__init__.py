"""The numerical core: plant, fractional operators, RBF network, trajectories, disturbances,
controllers, the sampled-data loop and the metrics.

Plain NumPy/SciPy/numba. Nothing here imports Hydra, OmegaConf, MCAP, pandas or matplotlib:
the edges (:mod:`nhmr_exp.experiment`, :mod:`nhmr_exp.recording`, :mod:`nhmr_exp.report`,
:mod:`nhmr_exp.app`, :mod:`nhmr_exp.cli`) build on it, never the other way round.
"""
