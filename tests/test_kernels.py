"""Kernel vectors of eqs (10)-(11)."""

import numpy as np
import pytest

from kinrefine.systems.kernels import PhaseKernels


def test_centres_evenly_spread_in_time():
    dut = PhaseKernels.evenly_in_time(11, alpha_s=2.0)
    # c_j = exp(-alpha_s (j-1)/(N-1)): log-phases equally spaced from 0 to -2.
    np.testing.assert_allclose(np.log(dut.c), -np.linspace(0.0, 2.0, 11), atol=1e-15)
    assert dut.num_kernels == 11


def test_forcing_vector_carries_the_phase_factor():
    dut = PhaseKernels.evenly_in_time(20, alpha_s=2.0)
    for s in (1.0, 0.5, 0.2):
        # Normalised kernels sum to 1, so x(s) sums to s (eq 10).
        assert abs(dut.forcing_vector(s).sum() - s) < 1e-14
    np.testing.assert_allclose(
        dut.forcing_matrix(np.array([0.5]))[0], dut.forcing_vector(0.5)
    )


def test_profile_kernels_encode_constant_one():
    dut = PhaseKernels.evenly_in_time(20, alpha_s=2.0)
    s = np.linspace(np.exp(-2.0), 1.0, 200)
    # docs/method.md, slip 2: without the factor s, w_nu = 1 gives nu(s) = 1.
    np.testing.assert_allclose(dut.profile_matrix(s) @ np.ones(20), 1.0, atol=1e-14)


@pytest.mark.parametrize("bad", [1, 0, 2.5, -3])
def test_rejects_bad_kernel_counts(bad):
    with pytest.raises(ValueError, match="num_kernels"):
        PhaseKernels.evenly_in_time(bad, alpha_s=2.0)
