"""Shared fixtures and helpers for the test suite."""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: see swimmer/__init__.py

import numpy as np
import pytest


def finite_difference(func, x: np.ndarray, h: float = 1e-3) -> np.ndarray:
    """Sixth-order central differences of ``func`` (array-valued) at ``x``; leading axis = component of ``x``."""
    x = np.asarray(x, dtype=float)
    weights = {1: 45.0, 2: -9.0, 3: 1.0}
    out = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e[i] = h
        out.append(sum(w * (func(x + s * e) - func(x - s * e)) for s, w in weights.items()) / (60.0 * h))
    return np.stack(out)


@pytest.fixture(scope="session", autouse=True)
def fresh_surrogate_cache(tmp_path_factory):
    """Build surrogates afresh in every test session (never reuse a user's cache)."""
    os.environ["SWIMMER_CACHE"] = str(tmp_path_factory.mktemp("surrogates"))


@pytest.fixture
def rng():
    return np.random.default_rng(20121213)
