"""Shared fixtures: seeded random generators, the case-count knob and a hypothesis profile.

Environment:
  SQAM_TEST_CASES  scale of the randomized tests (default 100: the geometry suite then runs in
                   well under 90 s on 2 cores; CI may raise it). Each test derives its own case
                   counts from it.
  SQAM_TEST_SEED   base seed (default 20261213). Every test gets a generator seeded from the base
                   seed and its own node id, so a failure reproduces by re-running that test alone.
"""
from __future__ import annotations

import os
import zlib

import numpy as np
import pytest

try:
    from hypothesis import HealthCheck, settings

    settings.register_profile(
        "sqam",
        derandomize=True,  # fixed examples: failures reproduce, runs are comparable
        deadline=None,
        max_examples=max(20, int(os.environ.get("SQAM_TEST_CASES", "100"))),
        suppress_health_check=[HealthCheck.too_slow],
        database=None,
    )
    settings.load_profile(os.environ.get("SQAM_HYPOTHESIS_PROFILE", "sqam"))
except ImportError:  # hypothesis is a test dependency; the property tests skip without it
    pass

import sq_cases  # noqa: E402  (tests/ is on sys.path in pytest's default import mode)

CASES = int(os.environ.get("SQAM_TEST_CASES", "100"))
BASE_SEED = int(os.environ.get("SQAM_TEST_SEED", "20261213"))


@pytest.fixture
def cases() -> int:
    """Scale of the randomized tests (env SQAM_TEST_CASES)."""
    return CASES


@pytest.fixture
def rng(request) -> np.random.Generator:
    """A generator seeded from SQAM_TEST_SEED and the test's node id (stable across runs)."""
    return np.random.default_rng([BASE_SEED, zlib.crc32(request.node.nodeid.encode())])


def pytest_report_header(config):
    return f"sqam: SQAM_TEST_CASES={CASES}, SQAM_TEST_SEED={BASE_SEED}"


def pytest_terminal_summary(terminalreporter):
    """Print the worst agreement levels measured by the geometry tests (for the record)."""
    if not sq_cases.WORST:
        return
    terminalreporter.section("sqam geometry: worst measured differences")
    for name in sorted(sq_cases.WORST):
        value, tol = sq_cases.WORST[name]
        terminalreporter.write_line(f"{name:<58s} {value:10.3e}  (tolerance {tol:.1e})")


@pytest.fixture(scope="module")
def am():
    """The bundled flight model (C++, config/am.yaml)."""
    from sqam_tools import AerialManipulator

    return AerialManipulator()


@pytest.fixture(scope="module")
def ref_am():
    """The numpy reference's model of the same file."""
    from sqam_tools.config import load_config
    from sqam_tools.reference.model import AerialManipulator

    return AerialManipulator(load_config())  # the reference takes the validated dict
