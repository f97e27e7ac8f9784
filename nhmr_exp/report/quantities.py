"""The one table of the report's per-run quantities (Table 1's columns): where each comes from in
``metrics.json`` and how it is written in Markdown, LaTeX and on a figure axis.

Every report module takes the quantities, their order, labels, symbols and units from
:data:`QUANTITIES`; a new Table-1 quantity is one row here (and its metric in
:func:`nhmr_exp.model.metrics.compute_metrics`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["QUANTITIES", "Quantity"]


def _one(parts: list[np.ndarray]) -> np.ndarray:
    return parts[0]


def _peak(parts: list[np.ndarray]) -> np.ndarray:
    """max(|right|, |left|) (NaN if either is NaN); where both are NaN, the combined metric."""
    right, left, combined = parts
    with np.errstate(invalid="ignore"):
        peak = np.maximum(np.abs(right), np.abs(left))
    return np.where(np.isnan(right) & np.isnan(left), combined, peak)


def _mean_of_wheels(parts: list[np.ndarray]) -> np.ndarray:
    return 0.5 * (parts[0] + parts[1])


@dataclass(frozen=True)
class Quantity:
    """One per-run quantity of the report.

    Attributes
    ----------
    key : str
        Its column in the report's tables (``L2_eta1``).
    metrics : tuple of str
        The ``metrics.json`` keys it is computed from (:mod:`nhmr_exp.model.metrics`).
    combine : callable
        ``combine([array per metric key]) -> array``: the quantity per run, shape (n,).
    label : str
        Plain text, as in a sentence (``peak |τ|``); :meth:`heading` capitalises it.
    unit : str
        SI unit in plain text (``N·m``).
    tex : str
        LaTeX symbol of the Table-1 header (``$\\max|\\tau|$``).
    tex_unit : str
        The unit in LaTeX text mode (``N\\,m``).
    axis : str
        A figure's axis label with its unit (matplotlib mathtext).
    """

    key: str
    metrics: tuple[str, ...]
    combine: Callable[[list[np.ndarray]], np.ndarray]
    label: str
    unit: str
    tex: str
    tex_unit: str
    axis: str

    def heading(self, *, unit: bool = True, capital: bool = True, markdown: bool = True) -> str:
        """A table heading: ``Peak \\|τ\\| [N·m]`` (Markdown escapes ``|``); ``capital=False``
        keeps the label's first letter, ``unit=False`` leaves the unit out."""
        text = self.label[:1].upper() + self.label[1:] if capital else self.label
        if unit and self.unit:
            text += f" [{self.unit}]"
        return text.replace("|", "\\|") if markdown else text

    def of(self, column: Callable[[str], np.ndarray]) -> np.ndarray:
        """The quantity per run from ``column(metric key) -> array`` (NaN where a key is missing)."""
        return self.combine([column(k) for k in self.metrics])

    def of_run(self, metrics: Mapping[str, object]) -> float:
        """The quantity of one run from its ``metrics`` mapping (NaN where a key is missing)."""

        def value(k: str) -> np.ndarray:
            try:
                return np.array([float(metrics.get(k, np.nan))])  # type: ignore[arg-type]
            except (TypeError, ValueError):
                return np.array([np.nan])

        return float(self.of(value)[0])


#: The report's quantities in table order: L² of η1 [m] and η2 [rad] (eq. 29), the peak wheel
#: torque [N m], the control energy ∫‖τ‖² dt [N² m² s] and the chattering (total variation of τ
#: per second, mean of both wheels) [N m / s].
QUANTITIES: dict[str, Quantity] = {
    q.key: q
    for q in (
        Quantity(
            key="L2_eta1",
            metrics=("l2.eta1",),
            combine=_one,
            label="L² η1",
            unit="m",
            tex=r"$L^2[\eta_1]$",
            tex_unit="m",
            axis=r"$L^2[\eta_1]$ [m]",
        ),
        Quantity(
            key="L2_eta2",
            metrics=("l2.eta2",),
            combine=_one,
            label="L² η2",
            unit="rad",
            tex=r"$L^2[\eta_2]$",
            tex_unit="rad",
            axis=r"$L^2[\eta_2]$ [rad]",
        ),
        Quantity(
            key="peak_tau",
            metrics=("peak_tau.right", "peak_tau.left", "peak_tau"),
            combine=_peak,
            label="peak |τ|",
            unit="N·m",
            tex=r"$\max|\tau|$",
            tex_unit=r"N\,m",
            axis=r"peak $|\tau|$ [N$\cdot$m]",
        ),
        Quantity(
            key="energy",
            metrics=("energy",),
            combine=_one,
            label="energy",
            unit="N²·m²·s",
            tex=r"$E$",
            tex_unit=r"N$^2$m$^2$s",
            axis=r"energy $\int\|\tau\|^2 dt$ [N$^2$m$^2$s]",
        ),
        Quantity(
            key="chattering",
            metrics=("chattering.right", "chattering.left"),
            combine=_mean_of_wheels,
            label="chattering",
            unit="N·m/s",
            tex=r"$C$",
            tex_unit=r"N\,m/s",
            axis=r"chattering [N$\cdot$m/s]",
        ),
    )
}
