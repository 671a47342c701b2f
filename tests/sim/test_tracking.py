"""The simulated receiver's DLL against the closed-form early-late multipath error, and its
tracking logic (path choice, loss, re-acquisition)."""

import numpy as np

from pgnss_graph.sim.tracking import LoopState, choose_paths, chip_length_m, dll_lock, update_loops

TC = chip_length_m(np.array(["G01"]))[0]  # 293.05 m


def test_chip_lengths():
    assert abs(TC - 293.052) < 0.01
    assert abs(chip_length_m(np.array(["C11"]))[0] - TC / 2) < 1e-9


def test_single_path_locks_on_its_delay():
    tau, prompt = dll_lock(np.array([[17.0]]), np.array([[0.6 * np.exp(0.3j)]]), np.array([0]),
                           np.array([TC]), 0.2)
    assert abs(tau[0] - 17.0) < 1e-6 and abs(prompt[0] - 0.6 * np.exp(0.3j)) < 1e-9


def test_multipath_error_matches_the_early_late_closed_form():
    # Direct path at 0, a reflection alpha at delta (beyond half the spacing, within a chip less
    # half the spacing): the early and late arms both see the slopes of both triangles, and
    # equal powers give tau = +alpha d Tc / 2 in phase, -alpha d Tc / 2 in anti-phase.
    d = 0.2
    for alpha, delta in ((0.5, 100.0), (0.3, 60.0), (0.7, 200.0)):
        for sign in (1.0, -1.0):
            tau, _ = dll_lock(np.array([[0.0, delta]]), np.array([[1.0, sign * alpha]]), np.array([0]),
                              np.array([TC]), d)
            assert abs(tau[0] - sign * alpha * d * TC / 2) < 1e-6
    # A reflection beyond a chip and a half leaves the direct path's lock alone.
    tau, _ = dll_lock(np.array([[0.0, 1.6 * TC]]), np.array([[1.0, 0.9]]), np.array([0]), np.array([TC]), d)
    assert abs(tau[0]) < 1e-6
    # Locked on the reflection (line of sight gone), a weaker later path pulls it likewise.
    tau, _ = dll_lock(np.array([[20.0, 120.0]]), np.array([[0.4, 0.2]]), np.array([0]), np.array([TC]), d)
    assert abs(tau[0] - (20.0 + 0.5 * d * TC / 2)) < 1e-6


def test_wide_correlator_suffers_more_multipath():
    args = (np.array([[0.0, 60.0]]), np.array([[1.0, 0.5]]), np.array([0]), np.array([TC]))
    narrow, _ = dll_lock(*args, 0.1)
    wide, _ = dll_lock(*args, 1.0)
    assert 0 < narrow[0] < wide[0]


def test_loop_stays_on_its_path_unless_another_is_clearly_stronger():
    st = LoopState(np.array([7, 9]), np.array([True, True]), np.zeros(2))
    sat = np.array([0, 0, 1, 1])
    key = np.array([7, 8, 9, 10])
    # Satellite 0: its path (7) 2 dB weaker than path 8 -> stays; satellite 1: path 10 is 6 dB
    # stronger than its path 9 -> jumps.
    power = np.array([10 ** (-0.2), 1.0, 10 ** (-0.6), 1.0])
    chosen, jumped = choose_paths(st, 2, sat, key, power, 3.0)
    assert chosen.tolist() == [0, 3] and jumped.tolist() == [False, True]


def test_loss_and_reacquisition():
    st = LoopState.empty(1)
    key = np.array([5])
    seq = [40.0, 40.0, 20.0, 24.0, 27.0, 27.0, 27.0]  # threshold 23, acquisition 26, 1 s at 1 Hz
    got = []
    for i, c in enumerate(seq):
        tracking, _ = update_loops(st, np.array([c]), key, 23.0, 3.0, 1.0, 1.0, first=i == 0)
        got.append(bool(tracking[0]))
    # Lost at 20 dB-Hz; 24 is above the tracking threshold but below acquisition; then it must
    # stay above 26 for a second before the loop is back.
    assert got == [True, True, False, False, False, True, True]
    assert st.key.tolist() == [5]
