"""Recursive Bayesian hypothesis test over the bank (docs/model.md §5), for B robots at once.

    log σ_j(k) = log σ_j(k−1) + log p_j(k) − log Σ_l exp(log σ_l(k−1) + log p_l(k))

computed with a log-sum-exp so that likelihoods like e^−28000 neither underflow nor divide by
zero; then every σ_j is raised to the floor and the others rescaled so that Σ σ_j = 1 again
(:func:`apply_floor`), so no hypothesis can lock out.  The probability-weighted state and covariance
are the usual mixture moments (:func:`mix`).

Shapes: k robots updated this tick, 3 hypotheses (0 fault-free, 1 right, 2 left).
"""

from __future__ import annotations

import numpy as np


def apply_floor(sigma: np.ndarray, floor: float) -> np.ndarray:
    """Project probabilities (k, 3) onto {σ >= floor, Σσ = 1}: floored entries fixed, the rest rescaled."""
    fixed = sigma < floor
    out = sigma
    for iteration in range(sigma.shape[-1]):
        if iteration:  # a rescale may have pushed more entries below the floor
            fixed = fixed | (out < floor)
        free_mass = 1.0 - floor * fixed.sum(axis=-1, keepdims=True)
        free_sum = np.where(fixed, 0.0, out).sum(axis=-1, keepdims=True)
        out = np.where(fixed, floor, out * free_mass / free_sum)
        if not (out < floor * (1.0 - 1e-12)).any():
            break
    return out


def update_probabilities(sigma: np.ndarray, loglik: np.ndarray, floor: float) -> np.ndarray:
    """One Bayesian step in the log domain: sigma (k, 3) prior, loglik (k, 3) -> posterior (k, 3)."""
    log_post = np.log(sigma) + loglik
    log_post -= log_post.max(axis=-1, keepdims=True)
    post = np.exp(log_post)
    post /= post.sum(axis=-1, keepdims=True)
    return apply_floor(post, floor)


def mix(states: np.ndarray, covs: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """ẑ = Σ σ_j ẑ_j and P = Σ σ_j [P_j + (ẑ_j − ẑ)(ẑ_j − ẑ)ᵀ].

    states (B, 3, n), covs (B, 3, n, n), sigma (B, 3) -> (B, n), (B, n, n).  The heading is mixed
    through the differences to filter 0's heading, wrapped, so ±π does not average to 0.
    """
    ref = states[:, :1, :]  # (B, 1, n), a view: nothing below writes into it
    d = states - ref
    d[..., 2] = d[..., 2] - 2.0 * np.pi * np.ceil((d[..., 2] - np.pi) / (2.0 * np.pi))
    mean_d = np.einsum("bj,bjn->bn", sigma, d)
    dev = d - mean_d[:, None, :]
    cov = np.einsum("bj,bjmn->bmn", sigma, covs + dev[..., :, None] * dev[..., None, :])
    mean = ref[:, 0, :] + mean_d
    mean[:, 2] = mean[:, 2] - 2.0 * np.pi * np.ceil((mean[:, 2] - np.pi) / (2.0 * np.pi))
    return mean, cov
