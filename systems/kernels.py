"""Radial basis kernels over the phase variable, eq (10) and eq (11).

Centres are evenly spread in *time*: with the phase s = exp(-alpha_s t / tau),
``c_j = exp(-alpha_s (j - 1) / (N - 1))`` for j = 1..N, so c_1 = 1 (start of
the path) and c_N = exp(-alpha_s) (its end).  Widths come from the spacing,
``h_j = 1 / (c_{j+1} - c_j)^2`` (h_N = h_{N-1}), so neighbouring kernels cross
at exp(-1/4) of their peak: enough overlap for a smooth forcing term, little
enough that one kernel's weight stays local.

Two kernel vectors are used (docs/method.md, slip 2):

* the forcing-term vector x(s) of eq (10), normalised and multiplied by s, so
  the forcing term fades as s -> 0 and the system converges to its goal;
* the speed-profile vector of eq (11) *without* the factor s.  With the
  factor, nu(s) -> 0 at the end of the path and nu = 1 could not be
  represented; normalised kernels make w_nu = 1 encode nu(s) = 1 exactly.
"""

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PhaseKernels:
    """N Gaussian kernels over the phase, with centres ``c`` and widths ``h``."""

    c: np.ndarray
    h: np.ndarray

    @classmethod
    def evenly_in_time(cls, num_kernels: int, alpha_s: float) -> "PhaseKernels":
        """Kernels whose centres are evenly spread in time along [0, tau]."""
        if int(num_kernels) != num_kernels or num_kernels < 2:
            raise ValueError(
                f"num_kernels must be an integer of at least 2, got {num_kernels!r}"
            )
        num_kernels = int(num_kernels)
        c = np.exp(-alpha_s * np.arange(num_kernels) / (num_kernels - 1))
        spacing = np.diff(c)
        h = np.empty(num_kernels)
        h[:-1] = 1.0 / spacing**2
        h[-1] = h[-2]
        c.setflags(write=False)
        h.setflags(write=False)
        return cls(c=c, h=h)

    @property
    def num_kernels(self) -> int:
        return self.c.shape[0]

    def psi(self, s: float) -> np.ndarray:
        """The unnormalised kernels Psi_j(s) = exp(-h_j (s - c_j)^2)."""
        return np.exp(-self.h * (s - self.c) ** 2)

    def forcing_vector(self, s: float) -> np.ndarray:
        """Eq (10): x(s) = s [Psi_1 .. Psi_N] / sum_j Psi_j."""
        psi = self.psi(s)
        return psi * (s / psi.sum())

    def forcing_matrix(self, s: np.ndarray) -> np.ndarray:
        """Eq (10) for a vector of phases: the (K, N) kernel matrix."""
        s = np.asarray(s, dtype=float)[:, None]
        psi = np.exp(-self.h * (s - self.c) ** 2)
        return psi * (s / psi.sum(axis=1, keepdims=True))

    def profile_matrix(self, s: np.ndarray) -> np.ndarray:
        """Eq (11) kernels without the factor s (docs/method.md, slip 2): (K, N)."""
        s = np.asarray(s, dtype=float)[:, None]
        psi = np.exp(-self.h * (s - self.c) ** 2)
        return psi / psi.sum(axis=1, keepdims=True)
