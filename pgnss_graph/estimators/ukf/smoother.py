"""Unscented Rauch-Tung-Striebel smoother over a pass of the filter (Sarkka 2008, in the
filter's error-state form on the manifold).

The filter runs forward as always; per epoch k it keeps its prediction (x-_k, P-_k), its
posterior (x+_k, P+_k) and the map F_k with (tangent error of x-_k) ~ F_k (tangent error of
x+_{k-1}) + noise (:meth:`SigmaPointFilter.mark`: the statistical linearisation of every
unscented prediction in between, composed with the exact maps of the clone's augmentation and
marginalisation). Backwards, from the last posterior:

    C_k  = P+_k F_{k+1}^T                        Cov(x+_k, x-_{k+1})
    G_k  = C_k (P-_{k+1})^-1
    x^s_k = x+_k [+] G_k (x^s_{k+1} [-] x-_{k+1})
    P^s_k = P+_k + G_k (P^s_{k+1} - P-_{k+1}) G_k^T

This is the unscented RTS smoother: its cross-covariance C_k is the unscented transform's own
(Cov(x, y) = P F^T exactly), so on a linear-Gaussian model it is the Kalman RTS smoother
(tested against a batch least-squares solution). It is offline: x^s_k uses every epoch after k.

Why the state smoothed is the posterior *with* the previous pose's clone: the odometry of epoch
k + 1 measures the pose of k against that of k + 1, so the navigation state alone is not Markov
for the measurements; the filter's full state between epochs (navigation state plus the clone of
the previous pose) is, and the clone is what the filter itself carries (stochastic cloning). The
smoother therefore needs no model of its own: it reuses the filter's predictions exactly.

As in the filter, covariances are kept in the tangent space of the mean they were computed at;
moving P^s_{k+1} from the tangent at x^s_{k+1} to that at x-_{k+1} is neglected (first order in
the correction). A segment ends where the filter restarts (no prediction links the epochs).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .sigma_points import State, StateBatch, sym


@dataclass
class SmootherStep:
    """What the smoother keeps of one filter epoch.

    Attributes
    ----------
    prior_x, prior_P : the prediction of this epoch (None: the filter (re)started here)
    transition : (dim, dim_prev) tangent map from the previous epoch's posterior to this prediction
    post_x, post_P : the posterior of this epoch (same layout as the prediction)
    """

    prior_x: State | None
    prior_P: np.ndarray | None
    transition: np.ndarray | None
    post_x: State
    post_P: np.ndarray


def rts_smooth(steps: list[SmootherStep]) -> list[tuple[State, np.ndarray]]:
    """Smoothed (state, tangent covariance) per step, in order (see the module docstring).

    Raises
    ------
    ValueError : a step that continues a segment without its prediction's transition, or whose
        transition does not fit the previous posterior and its own prediction
    """
    out: list[tuple[State, np.ndarray] | None] = [None] * len(steps)
    for k in range(len(steps) - 1, -1, -1):
        st = steps[k]
        nxt = steps[k + 1] if k + 1 < len(steps) else None
        if nxt is None or nxt.prior_x is None:  # the end of a segment: the filter's posterior
            out[k] = (st.post_x, st.post_P)
            continue
        T = nxt.transition
        if T is None or nxt.prior_P is None:
            raise ValueError(f"step {k + 1} continues a segment but has no transition from step {k}")
        if T.shape != (nxt.prior_P.shape[0], st.post_P.shape[0]):
            raise ValueError(f"step {k + 1}: transition {T.shape} does not map the posterior of step {k} "
                             f"({st.post_P.shape[0]}) to its prediction ({nxt.prior_P.shape[0]})")
        xs, Ps = out[k + 1]
        C = st.post_P @ T.T
        G = np.linalg.solve(nxt.prior_P, C.T).T  # C (P-)^-1, P- symmetric
        lay = nxt.prior_x.layout
        d = lay.local(StateBatch(lay, xs.vec[None], xs.rots[None]), nxt.prior_x)[0]
        x = st.post_x.layout.retract(st.post_x, G @ d)[0]
        out[k] = (x, sym(st.post_P + G @ (Ps - nxt.prior_P) @ G.T))
    return out  # type: ignore[return-value]


__all__ = ["SmootherStep", "rts_smooth"]
