"""The unscented RTS smoother (``estimators.ukf.smoother``) against an independent computation.

On a linear-Gaussian model the unscented filter is the Kalman filter, and the smoothed states
are the batch least-squares solution of all measurements at once (the posterior means and
marginal covariances of the whole trajectory), solved here from the normal equations without
any filter. The model has what the navigator's filter has: several unscented predictions
between epochs, a clone of the previous position (stochastic cloning) and a relative
measurement against it (the odometry's form), absolute fixes on some epochs only.
"""

import numpy as np
import pytest

from pgnss_graph.estimators.ukf import Block, SigmaPointFilter, State, StateBatch, vector_layout
from pgnss_graph.estimators.ukf.smoother import SmootherStep, rts_smooth

DT, N_CHUNKS, N_EPOCHS = 1.0, 3, 12
F1 = np.eye(4)
F1[0, 2] = F1[1, 3] = DT / N_CHUNKS
G1 = np.array([[0.5 * (DT / N_CHUNKS) ** 2, 0], [0, 0.5 * (DT / N_CHUNKS) ** 2], [DT / N_CHUNKS, 0],
               [0, DT / N_CHUNKS]])
Q1 = 0.4 * G1 @ G1.T + 1e-6 * np.eye(4)
R_REL = np.array([[0.05, 0.01], [0.01, 0.08]])  # odometry-like: p_k - p_(k-1)
R_ABS = np.diag([2.0, 3.0])  # a fix
X0, P0 = np.array([0.0, 0.0, 5.0, 1.0]), np.diag([9.0, 9.0, 1.0, 1.0])
CLONE = [Block("c", "vec", 2)]


def _measurements(seed: int = 4):
    rng = np.random.default_rng(seed)
    x, xs = X0 + rng.multivariate_normal(np.zeros(4), P0), []
    for _ in range(N_EPOCHS):
        xs.append(x.copy())
        for _ in range(N_CHUNKS):
            x = F1 @ x + rng.multivariate_normal(np.zeros(4), Q1)
    rel = {k: xs[k][:2] - xs[k - 1][:2] + rng.multivariate_normal(np.zeros(2), R_REL) for k in range(1, N_EPOCHS)}
    fix = {k: xs[k][:2] + rng.multivariate_normal(np.zeros(2), R_ABS) for k in range(N_EPOCHS) if k % 3 == 0}
    return rel, fix


def _filter_pass(rel, fix) -> list[SmootherStep]:
    lay = vector_layout(4)
    f = SigmaPointFilter(lay, State(lay, X0.copy(), np.zeros((0, 3, 3))), P0)
    steps = []
    for k in range(N_EPOCHS):
        prior = (None, None, None)
        if k:
            for _ in range(N_CHUNKS):
                f.predict(lambda X: StateBatch(X.layout, np.c_[X.vec[:, :4] @ F1.T, X.vec[:, 4:]], X.rots),
                          np.pad(Q1, (0, f.layout.dim - 4)))
            prior = (f.x.copy(), f.P.copy(), f.transition)
            f.update(lambda s: s["x"][:2] - s["c"], rel[k], R_REL)
        if k in fix:
            f.update(lambda s: s["x"][:2], fix[k], R_ABS)
        steps.append(SmootherStep(*prior, f.x.copy(), f.P.copy()))
        f.mark()
        f.marginalize(["c"])
        J = np.zeros((2, f.layout.dim))
        J[:, :2] = np.eye(2)
        f.augment(CLONE, f.x["x"][:2].copy(), np.zeros((0, 3, 3)), J)
    return steps


def _batch_solution(rel, fix):
    """Means (N, 4) and marginal covariances (N, 4, 4) from the normal equations of all
    measurements: the prior on x_0, the dynamics between epochs, the relative and absolute
    position measurements."""
    F, Q = np.eye(4), np.zeros((4, 4))
    for _ in range(N_CHUNKS):
        F, Q = F1 @ F, F1 @ Q @ F1.T + Q1
    n = 4 * N_EPOCHS
    Lam, b = np.zeros((n, n)), np.zeros(n)

    def add(A: np.ndarray, cols: list[int], z: np.ndarray, R: np.ndarray) -> None:
        """One residual A x[cols] - z with covariance R."""
        W = np.linalg.inv(R)
        idx = np.concatenate([np.arange(4 * c, 4 * c + 4) for c in cols])
        Lam[np.ix_(idx, idx)] += A.T @ W @ A
        b[idx] += A.T @ W @ z

    add(np.eye(4), [0], X0, P0)
    for k in range(1, N_EPOCHS):
        add(np.hstack([-F, np.eye(4)]), [k - 1, k], np.zeros(4), Q)
        H = np.zeros((2, 8))
        H[:, :2], H[:, 4:6] = -np.eye(2), np.eye(2)
        add(H, [k - 1, k], rel[k], R_REL)
    for k, z in fix.items():
        add(np.eye(4)[:2], [k], z, R_ABS)
    cov = np.linalg.inv(Lam)
    mean = cov @ b
    return mean.reshape(N_EPOCHS, 4), np.array([cov[4 * k:4 * k + 4, 4 * k:4 * k + 4] for k in range(N_EPOCHS)])


def test_smoothed_states_are_the_batch_least_squares_solution():
    rel, fix = _measurements()
    steps = _filter_pass(rel, fix)
    smoothed = rts_smooth(steps)
    mean, cov = _batch_solution(rel, fix)
    for k, (x, P) in enumerate(smoothed):
        np.testing.assert_allclose(x["x"], mean[k], atol=1e-7)
        np.testing.assert_allclose(P[:4, :4], cov[k], atol=1e-7)
        if k:  # the clone of the previous position is smoothed with it
            np.testing.assert_allclose(x["c"], mean[k - 1][:2], atol=1e-7)
    # the filter alone is not the batch solution before the last epoch (it has not seen the rest)
    assert np.abs(steps[0].post_x["x"] - mean[0]).max() > 0.05
    np.testing.assert_allclose(steps[-1].post_x["x"], mean[-1], atol=1e-7)
    # and smoothing never increases a variance
    for st, (_, P) in zip(steps, smoothed):
        assert np.all(np.diag(P) <= np.diag(st.post_P) + 1e-12)


def test_a_restart_splits_the_segments_and_a_broken_chain_is_refused():
    rel, fix = _measurements(5)
    steps = _filter_pass(rel, fix)
    restart = SmootherStep(None, None, None, steps[6].post_x, steps[6].post_P)
    split = rts_smooth(steps[:6] + [restart] + steps[7:])
    alone = rts_smooth(steps[:6])
    for (a, Pa), (b, Pb) in zip(split[:6], alone):
        np.testing.assert_array_equal(a.vec, b.vec)
        np.testing.assert_array_equal(Pa, Pb)
    for (a, Pa), (b, Pb) in zip(split[6:], rts_smooth([restart] + steps[7:])):
        np.testing.assert_array_equal(a.vec, b.vec)
        np.testing.assert_array_equal(Pa, Pb)
    broken = steps[:3] + [SmootherStep(steps[3].prior_x, steps[3].prior_P, None, steps[3].post_x, steps[3].post_P)]
    with pytest.raises(ValueError, match="no transition"):
        rts_smooth(broken)
    wrong = SmootherStep(steps[3].prior_x, steps[3].prior_P, np.eye(4), steps[3].post_x, steps[3].post_P)
    with pytest.raises(ValueError, match="does not map"):
        rts_smooth(steps[:3] + [wrong])
