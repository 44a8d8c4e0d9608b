"""Navigation filter: strapdown INS with an error-state EKF (see :mod:`harness.fusion.ekf`)."""

from harness.fusion.ekf import (
    ErrorTerm,
    Estimate,
    FilterConfig,
    Kind,
    Measurement,
    NavSolution,
    StreamingFilter,
    UpdateRecord,
    VisionGuard,
    baro_measurements,
    navigation_error,
    nees,
    perturbed_init,
    run_filter,
)

__all__ = [
    "ErrorTerm",
    "Estimate",
    "FilterConfig",
    "Kind",
    "Measurement",
    "NavSolution",
    "StreamingFilter",
    "UpdateRecord",
    "VisionGuard",
    "baro_measurements",
    "navigation_error",
    "nees",
    "perturbed_init",
    "run_filter",
]
