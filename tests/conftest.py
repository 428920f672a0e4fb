"""Shared fixtures. Real photographs live in ../shared/real (test data only, never copied here)."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REAL = SHARED / "real"
REFERENCE = SHARED / "reference"


@pytest.fixture
def real_dir():
    """Folder of real photographs; skips the test cleanly when ../shared/real is absent."""
    if not REAL.is_dir():
        pytest.skip("real photographs (../shared/real) not available")
    return REAL


@pytest.fixture
def reference_dir():
    if not REFERENCE.is_dir():
        pytest.skip("reference values (../shared/reference) not available")
    return REFERENCE
