"""Reward shaping: the Gaussian Extrinsic Reward (GER, report §4.5 and §7)."""

from kuka_rl.rewards.ger import (
    ADDITIVE_MODES,
    DEFAULT_MAX_CORR,
    DEFAULT_MIN_SIGMA,
    DEFAULT_MIN_SUCCESSES,
    DEFAULT_REFIT_EVERY,
    MODES,
    SUPPORTED_DIMS,
    GaussianExtrinsicReward,
    GaussianParams,
    error_bound,
    fit_gaussian,
    gaussian_reward,
    regularise_correlation,
)

__all__ = [
    "ADDITIVE_MODES",
    "DEFAULT_MAX_CORR",
    "DEFAULT_MIN_SIGMA",
    "DEFAULT_MIN_SUCCESSES",
    "DEFAULT_REFIT_EVERY",
    "MODES",
    "SUPPORTED_DIMS",
    "GaussianExtrinsicReward",
    "GaussianParams",
    "error_bound",
    "fit_gaussian",
    "gaussian_reward",
    "regularise_correlation",
]
