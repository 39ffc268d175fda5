"""The main command's first updates against a committed curve (experiments/reference_curve.py says
why these updates and this tolerance hold across CPUs, and how the reference is regenerated)."""

import math

import pytest

from experiments import reference_curve


@pytest.mark.slow
def test_the_main_commands_first_updates_match_the_reference_curve(tmp_path):
    reference = reference_curve.read_reference()
    rows = reference_curve.first_updates(str(tmp_path / "run"))
    assert len(reference) == reference_curve.UPDATES and len(rows) == len(reference)
    assert list(rows[0]) == list(reference[0]), "progress.csv's columns moved"
    for got, want in zip(rows, reference):
        for column, value in want.items():
            a, b = float(got[column]), float(value)
            same = (math.isnan(a) and math.isnan(b)) or math.isclose(
                a, b, rel_tol=reference_curve.RTOL, abs_tol=reference_curve.ATOL
            )
            assert same, f"update {want['update']}, {column}: {a!r} against the reference's {b!r}"
