"""The phase loop linearised around a UR10 MultibodyPlant."""

import numpy as np
import pytest

from kinrefine.analysis import phase_loop
from kinrefine.analysis.phase_multibody import PhaseMultibodyLoop


@pytest.fixture(scope="module")
def dut():
    return PhaseMultibodyLoop()


def test_the_update_is_affine_in_k1(dut):
    # k1 multiplies the integrator's input only: A(k1) = A_0 + k1 E exactly
    # (to AutoDiff round-off, measured 1e-13 on entries of order 1).
    A0, E = dut.parts(1e5)
    np.testing.assert_allclose(dut.jacobian(1e5, 0.03), A0 + 0.03 * E, atol=1e-9)
    assert np.count_nonzero(np.abs(E) > 1e-12) > 0


def test_multibody_bound_is_the_reduced_one_within_a_quarter(dut):
    # The six-joint arm in Drake's discrete plant against the reduced
    # one-axis arm (same k_robot and mass at q_home, L = 3): k1* is 16-21 %
    # higher on 1e2-1e6 N/m (measured 1.21, 1.21, 1.20, 1.16 at 1e3, 1e4,
    # 1e5, 1e6): the reduced bound is on the safe side.
    for k_env in (1e3, 1e4, 1e5, 1e6):
        multibody = dut.critical_gain(k_env)
        reduced = phase_loop.critical_gain(dut.reduced_params(k_env))
        assert 1.0 < multibody / reduced < 1.25
        A0, E = dut.parts(k_env)
        radius = np.max(np.abs(np.linalg.eigvals(A0 + 1.01 * multibody * E)))
        assert radius > 1.0
