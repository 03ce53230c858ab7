"""Shared fixtures. The real ABC sample lives in tests/fixtures/abc (see its README for its source)."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
FIXTURES = Path(__file__).resolve().parent / "fixtures"
ABC_SAMPLE = FIXTURES / "abc" / "00000050"


@pytest.fixture(scope="session")
def abc_sample_dir() -> Path:
    """Folder of the real ABC model 00000050 (STEP, features YAML, stats, mesh)."""
    assert ABC_SAMPLE.is_dir(), f"ABC sample missing at {ABC_SAMPLE}"
    return ABC_SAMPLE


@pytest.fixture(scope="session")
def abc_step(abc_sample_dir) -> Path:
    return next(abc_sample_dir.glob("*_step_000.step"))


@pytest.fixture(scope="session")
def abc_features(abc_sample_dir) -> Path:
    return next(abc_sample_dir.glob("*_features_000.yml"))


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(1234)
