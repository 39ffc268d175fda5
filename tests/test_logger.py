"""The progress line: the update's time split, and a rate and ETA from recent updates only."""

from derl_rnn.run_files import logger


def test_the_eta_comes_from_recent_updates_not_the_compile(tmp_path, monkeypatch, capsys):
    now = [0.0]
    monkeypatch.setattr(logger.time, "time", lambda: now[0])
    log = logger.Logger(str(tmp_path), total_steps=64 * 100, title="t")
    row = {"episode_return": 1.0, "episode_length": 1.0, "rollout_s": 0.03, "update_s": 0.07}
    for update in range(1, 8):
        now[0] = 10.0 + 0.1 * (update - 1)  # the first update: 10 s of compiling, then 0.1 s each
        log.last_print = -1e9  # print every line
        log.log(64 * update, row)
    last = capsys.readouterr().err.strip().splitlines()[-1]
    assert "rollout 30 ms + update 70 ms" in last  # milliseconds: a REINFORCE update is short too
    assert abs(log.recent_rate() - 640) < 1e-6  # over the last 5 updates; since the start: 7 x 64 / 10.6 s = 42
    assert "640 steps/s | ETA 00:00:09" in last  # 93 updates of 64 steps left at 640 steps/s


def test_the_split_shows_seconds_from_one_second_up():
    assert (logger._duration(0.0424), logger._duration(1.26)) == ("42 ms", "1.3 s")
