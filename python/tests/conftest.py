"""Shared paths: the repository's fixtures, and the command line when $FGRCL names it."""

import os
import pathlib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[2]
FIXTURES = REPO / "python" / "tests" / "fixtures"
POSE3_EXAMPLE = REPO / "fg-solvers" / "tests" / "fixtures" / "pose3example_prior.g2o"
TWO_SCANS = REPO / "fg-assoc" / "tests" / "fixtures" / "two_scans.json"


@pytest.fixture
def fgrcl_cli():
    """The `fgrcl` binary ($FGRCL); CI sets it, so the comparison tests run there."""
    path = os.environ.get("FGRCL")
    if not path:
        pytest.skip("set FGRCL to the fgrcl binary to compare with the command line")
    return path
