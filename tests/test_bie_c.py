"""The C twin of the spectral fluid solver (``swimmer/fluid/bie.c``, for the FMUs that carry no
Python) against ``swimmer/fluid/bie.py``: the same discretisation, so the same matrix to round-off."""

import ctypes

import numpy as np
import pytest

from swimmer.fluid.added_mass import scaled_difference
from swimmer.fluid.bie import added_mass_bie
from swimmer.motion import kernel_build

LIB = ctypes.CDLL(str(kernel_build.library_path()))
LIB.swf_bie_workspace.restype = ctypes.c_long
LIB.swf_bie_workspace.argtypes = [ctypes.c_int] * 3
LIB.swf_bie.argtypes = [ctypes.c_double, ctypes.c_double, ctypes.c_int, ctypes.c_void_p, ctypes.c_int, ctypes.c_int,
                        ctypes.c_void_p, ctypes.c_void_p]


def c_bie(b: float, l: float, theta, nodes: int, upsample: int = 4) -> tuple[int, np.ndarray]:
    """``(status, raw added mass)`` from ``swf_bie``."""
    theta = np.ascontiguousarray(theta, dtype=float)
    n_links = theta.size + 1
    work = np.full(LIB.swf_bie_workspace(n_links, nodes, upsample), np.nan)
    out = np.full((3 * n_links, 3 * n_links), np.nan)
    status = LIB.swf_bie(b, l, n_links, theta.ctypes.data, nodes, upsample, work.ctypes.data, out.ctypes.data)
    return status, out


#: (b, l, theta, nodes): the validated range of b, one to four links, straight, bent and near contact
CASES = [
    (0.5, 1.2, [], 24),
    (0.01, 1.01, [0.3], 48),
    (0.1, 1.1, [0.3], 48),
    (0.1, 1.1, [-1.2], 96),
    (2.0, 2.1, [0.2], 128),
    (2.0, 2.1, [0.0], 64),
    (0.01, 1.01, [0.1, -0.2], 64),
    (0.3, 1.3, [0.4, 0.3], 96),
    (1.0, 1.5, [0.3, -0.5, 0.2], 48),
]


@pytest.mark.parametrize("b, l, theta, nodes", CASES)
def test_the_c_solver_gives_bie_py_matrix_to_round_off(b, l, theta, nodes):
    status, c = c_bie(b, l, theta, nodes)
    assert status == 0
    python = added_mass_bie(b, l, np.array(theta, dtype=float), nodes)
    # the two sum in different orders, and the dense solve amplifies that by its conditioning, which grows as
    # the links thin: measured 7e-17 .. 1.2e-15 (scaled) for b >= 0.1, 1.1e-14 and 2.4e-14 for b = 0.01; the
    # bound is 40 times the largest, and 100 times below the added mass's own accuracy (1e-10)
    assert scaled_difference(b, c, python) <= 1e-12


def test_the_upsampling_factor_is_the_python_one():
    _, c = c_bie(0.2, 1.2, [0.5], 32, upsample=3)
    assert scaled_difference(0.2, c, added_mass_bie(0.2, 1.2, np.array([0.5]), 32, upsample=3)) <= 1e-12


@pytest.mark.parametrize("b, l, nodes, upsample", [(0.0, 1.1, 32, 4), (-1.0, 1.1, 32, 4), (np.nan, 1.1, 32, 4),
                                                   (0.1, 1.1, 31, 4), (0.1, 1.1, 6, 4), (0.1, 1.1, 32, 0)])
def test_bad_arguments_are_refused_not_solved(b, l, nodes, upsample):
    status, out = c_bie(b, l, [0.1], nodes, upsample) if nodes >= 8 and upsample >= 1 else (
        LIB.swf_bie(b, l, 2, np.zeros(1).ctypes.data, nodes, upsample, None, None), None)
    assert status == 2
