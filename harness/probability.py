"""Chi-square quantiles without importing ``scipy.stats`` (which adds about a second to every start)."""

from __future__ import annotations

from scipy.special import gammaincinv

__all__ = ["chi2_quantile"]


def chi2_quantile(probability: float, dof: int) -> float:
    """The ``probability`` quantile of a chi-square distribution with ``dof`` degrees of freedom: the
    same formula as ``scipy.stats.chi2.ppf`` (``2 gammaincinv(dof / 2, p)``), so bit for bit its value."""
    return float(2.0 * gammaincinv(0.5 * dof, probability))
