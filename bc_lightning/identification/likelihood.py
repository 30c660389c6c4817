"""Per-step log-likelihoods of a trajectory's actions under a clone, and identification by score.

For a trajectory of L steps and clone k with action distribution pi_k(. | s_t):

* from the recorded *selected* actions: log pi_k(a_t | s_t);
* from the *taken* actions alone, for data that lacks the selected one, the sticky mixture
  p * 1[a_t = a_{t-1}] + (1 - p) * pi_k(a_t | s_t), with p the protocol's sticky probability.

A trajectory's score after n steps is the sum of its first min(n, L) terms; the predicted player
is the clone with the highest score.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from bc_lightning.env_rules import PAPER_RULES

#: Identification is reported at these numbers of observed steps, and at the full trajectory.
FULL = "full"


@torch.no_grad()
def clone_logits(model: torch.nn.Module, obs: torch.Tensor, batch: int = 256) -> np.ndarray:
    """Action logits of a clone: uint8 (N, 4, 84, 84) -> float64 (N, n_actions), in eval mode.

    The VAE imitators predict from z's mean here, so a score does not depend on sampling noise.
    """
    was = model.training
    model.eval()
    try:
        out = []
        for i in range(0, len(obs), batch):
            x = obs[i : i + batch].to(model.device)
            if hasattr(model, "encoder") and hasattr(model, "predictor"):
                logits = model.predictor(model.encoder(model.scale(x))[0])
            else:
                logits = model(x)
            out.append(logits.double().cpu().numpy())
        n_act = int(model.hparams["n_actions"])
        return np.concatenate(out) if out else np.zeros((0, n_act))
    finally:
        model.train(was)


def selected_loglik(logp: np.ndarray, selected: np.ndarray) -> np.ndarray:
    """log pi(a_t | s_t) per step: logp float (L, A), selected int (L,) -> float64 (L,)."""
    return np.asarray(logp, np.float64)[np.arange(len(selected)), np.asarray(selected, np.int64)]


def sticky_loglik(logp: np.ndarray, taken: np.ndarray, sticky_p: float = PAPER_RULES.sticky_p, *,
                  previous_known: bool = False, previous: int | None = None) -> np.ndarray:
    """log(p * 1[a_t = a_{t-1}] + (1 - p) * pi(a_t | s_t)) per step, from taken actions alone.

    Args:
        logp: float (L, A) log pi(. | s_t).
        taken: int (L,) the actions the emulator received.
        sticky_p: the probability that the previous taken action is repeated.
        previous_known: whether a taken action preceded step 0 (a random start phase did) even
            though it was not recorded; its value is then ``previous``, or, when ``None``,
            uniform over the A actions (a random action).
        previous: the action taken just before step 0, if known.

    Returns:
        float64 (L,). At step 0 without a preceding action there is no repeat: log pi(a_0 | s_0).
    """
    logp = np.asarray(logp, np.float64)
    taken = np.asarray(taken, np.int64)
    n, a = logp.shape if logp.ndim == 2 else (0, 0)
    pi = np.exp(logp[np.arange(n), taken])
    repeat = np.zeros(n)
    if n > 1:
        repeat[1:] = taken[1:] == taken[:-1]
    if n:
        if previous is not None:
            repeat[0] = float(taken[0] == previous)
        elif previous_known:
            repeat[0] = 1.0 / a  # P(a_0 = the unseen random action) for a uniform random action
        else:
            repeat[0] = 0.0
    mix = sticky_p * repeat + (1.0 - sticky_p) * pi
    if n and previous is None and not previous_known:
        mix[0] = pi[0]  # no previous action: nothing to repeat, the player's choice was taken
    return np.log(np.maximum(mix, 1e-300))


def unigram_logp(actions: np.ndarray, n_actions: int, length: int) -> np.ndarray:
    """The action-frequency baseline as a 'clone': log f(a), add-one smoothed, repeated (length, A)."""
    counts = np.bincount(np.asarray(actions, np.int64), minlength=n_actions).astype(np.float64) + 1.0
    return np.broadcast_to(np.log(counts / counts.sum()), (length, n_actions))


def prefix_scores(step_ll: np.ndarray, lengths: Sequence[int]) -> dict:
    """Score after each number of observed steps: float (L,) -> {n: sum of the first min(n, L), 'full': sum}."""
    c = np.concatenate([[0.0], np.cumsum(step_ll)])
    out = {int(n): float(c[min(int(n), len(step_ll))]) for n in lengths}
    out[FULL] = float(c[-1])
    return out


def identification(scores: np.ndarray, truth: np.ndarray) -> tuple[float, np.ndarray]:
    """Accuracy and confusion of arg-max identification.

    Args:
        scores: float (T, K), trajectory t's score under clone k.
        truth: int (T,), the player who played t.

    Returns:
        (accuracy, confusion float (K, K): rows the true player, columns the predicted one).
        Ties split the credit: a trajectory whose top score is shared by m clones counts 1/m for
        each, the expectation of breaking the tie at random, so identical clones score chance.
    """
    scores = np.asarray(scores, np.float64)
    truth = np.asarray(truth, np.int64)
    t, k = scores.shape
    conf = np.zeros((k, k))
    top = scores.max(axis=1, keepdims=True)
    tied = np.isclose(scores, top, rtol=1e-12, atol=1e-12)
    share = tied / tied.sum(axis=1, keepdims=True)
    for i in range(t):
        conf[truth[i]] += share[i]
    acc = float(share[np.arange(t), truth].mean()) if t else float("nan")
    return acc, conf
