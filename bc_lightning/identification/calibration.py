"""Temperature scaling (Guo et al., 2017): one scalar T per clone, fitted on its validation data.

A clone of a greedy player is nearly one-hot, so one disagreement costs a huge log-likelihood;
dividing the logits by the T that minimises the validation NLL makes its probabilities honest.
"""

from __future__ import annotations

import math

import numpy as np


def log_softmax(logits: np.ndarray) -> np.ndarray:
    """float (N, A) -> float64 (N, A) log-probabilities, row by row."""
    z = np.asarray(logits, np.float64)
    z = z - z.max(axis=1, keepdims=True)
    return z - np.log(np.exp(z).sum(axis=1, keepdims=True))


def nll(logits: np.ndarray, labels: np.ndarray, temperature: float) -> float:
    """Mean negative log-likelihood of ``labels`` int (N,) under softmax(logits (N, A) / T)."""
    lp = log_softmax(np.asarray(logits, np.float64) / temperature)
    return float(-lp[np.arange(len(labels)), labels].mean())


def fit_temperature(logits: np.ndarray, labels: np.ndarray, *, lo: float = 0.05, hi: float = 100.0,
                    iters: int = 80) -> float:
    """The T in [lo, hi] minimising :func:`nll`, by golden-section search on log T (deterministic).

    The NLL is convex in 1/T, so on log T it has one minimum; without validation samples T is 1.
    """
    labels = np.asarray(labels, np.int64)
    if len(labels) == 0:
        return 1.0
    a, b = math.log(lo), math.log(hi)
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    fc, fd = nll(logits, labels, math.exp(c)), nll(logits, labels, math.exp(d))
    for _ in range(iters):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - g * (b - a)
            fc = nll(logits, labels, math.exp(c))
        else:
            a, c, fc = c, d, fd
            d = a + g * (b - a)
            fd = nll(logits, labels, math.exp(d))
    return float(math.exp((a + b) / 2))
