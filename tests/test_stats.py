"""The IQM and its bootstrap interval against values worked by hand; the experiment tables without rliable."""

import argparse

import numpy as np
import pytest

from derl_rnn.analysis import stats
from derl_rnn.studies import experiment

needs_rliable = pytest.mark.skipif(not stats.available(), reason="needs the stats extra (rliable)")


@needs_rliable
def test_iqm_and_interval_by_hand():
    # 1..8: the middle half is 3, 4, 5, 6 -> 4.5; resampled, the IQM stays within the middle values' reach
    point, low, high = stats.iqm_ci(np.arange(1, 9), reps=500)
    assert point == 4.5 and 2 <= low < 4.5 < high <= 7
    assert stats.iqm_ci([7, 7, 7], reps=100) == (7.0, 7.0, 7.0)  # no spread, no interval
    # two tasks as strata: every resample keeps each task's runs, so two constant tasks give their IQM exactly
    assert stats.iqm_ci(np.array([[1, 10], [1, 10], [1, 10], [1, 10]]), reps=100)[1:] == (5.5, 5.5)
    # one outlier of four moves the IQM by nothing (the mean by 25)
    assert stats.iqm_ci([10, 10, 10, 110], reps=100)[0] == 10.0
    assert stats.format_ci(1234.4, 1000.0, 1500.6) == "1234 [1000, 1501]"


@needs_rliable
def test_the_same_runs_give_the_same_interval_and_leave_numpy_s_generator_as_it_was():
    scores = [-0.58, -0.54, -0.62, -0.55, -0.56]  # five seeds, where draws from an unseeded generator differ
    np.random.seed(7)
    before = np.random.get_state()[1].copy()
    first = [stats.iqm_ci(scores, reps=200) for _ in range(5)]
    assert all(ci == first[0] for ci in first)
    assert np.array_equal(np.random.get_state()[1], before)
    assert stats.iqm_ci(scores, reps=200, seed=1) != first[0]  # the seed is what fixes it


@needs_rliable
def test_performance_profile_figure(tmp_path):
    scores = {"a": np.array([[0.2, 0.9], [0.4, 1.0]]), "b": np.array([[0.1, 0.1], [0.3, 0.2]])}
    path = stats.plot_performance_profile(scores, np.linspace(0, 1, 11), str(tmp_path / "p.png"), "tau", "t", reps=50)
    assert open(path, "rb").read(4) == b"\x89PNG"


def test_tables_without_rliable_leave_the_iqm_columns_empty(monkeypatch, capsys):
    monkeypatch.setattr(stats, "available", lambda: False)
    args = argparse.Namespace(tiny=True, quick=False)
    assert experiment.iqm_cells(args, [100.0, None], [950.0, 400.0], 1000) == (None, None)
    experiment.stats_note()
    assert 'pip install -e ".[stats]"' in capsys.readouterr().out
