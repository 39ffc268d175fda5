"""Where a run's numbers go: TensorBoard (x-axis = env steps), progress.csv, a live progress line."""

from __future__ import annotations

import collections
import contextlib
import csv
import io
import os
import shutil
import sys
import time

from derl_rnn.system.files import naming, replace_atomically

PROGRESS = "progress.csv"
TENSORBOARD = "tb"
WALL_CLOCK = ("time", "steps_per_s", "rollout_s", "update_s", "iteration_s")  # columns that vary between identical runs
RECENT = 5  # updates the progress line's rate and ETA are measured over (the first, compiling, drops out)


def _duration(seconds: float) -> str:
    """'0.8 s' from a second up, '42 ms' below: a short update (REINFORCE's) still shows its split."""
    return f"{seconds:.1f} s" if seconds >= 1 else f"{seconds * 1000:.0f} ms"


def discard_logs(run_dir: str) -> None:
    """Remove the curve and the TensorBoard events (of a run that starts over)."""
    shutil.rmtree(os.path.join(run_dir, TENSORBOARD), ignore_errors=True)
    with contextlib.suppress(FileNotFoundError):
        os.remove(os.path.join(run_dir, PROGRESS))


def read_rows(path: str) -> list[dict[str, str]]:
    """The rows of a ``progress.csv``, without a last line that a kill cut short."""
    with open(path, newline="") as f:
        text = f.read()
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]
    return [r for r in csv.DictReader(io.StringIO(text)) if None not in r.values()]


class Logger:
    """Appends one row per update to ``progress.csv`` and to TensorBoard. A resumed run drops the
    rows logged after its checkpoint (that work is redone) and rewrites its TensorBoard events from
    the rows kept, so neither holds a point twice."""

    def __init__(self, run_dir: str, total_steps: int, title: str, resume_step: int | None = None):
        self.path = os.path.join(run_dir, PROGRESS)
        self.total, self.title = total_steps, title
        tb = os.path.join(run_dir, TENSORBOARD)
        kept = self._keep_rows_until(resume_step) if resume_step is not None else []
        shutil.rmtree(tb, ignore_errors=True)
        import tensorflow as tf  # here: reading a run's curve (read_rows) needs no TensorFlow

        self.summary = tf.summary
        self.writer = tf.summary.create_file_writer(tb)
        for row in kept:
            self._summarise(int(row["step"]), {k: float(v) for k, v in row.items() if k != "step"})
        self.fields: list[str] | None = list(kept[0]) if kept else None
        self.start, self.start_step, self.last_print = time.time(), resume_step or 0, 0.0
        self.recent = collections.deque([(0.0, self.start_step)], maxlen=RECENT + 1)  # (elapsed, step)
        self.tty = sys.stderr.isatty()

    def _keep_rows_until(self, step: int) -> list[dict[str, str]]:
        if not os.path.exists(self.path):
            return []
        rows = [r for r in read_rows(self.path) if int(r["step"]) <= step]
        with replace_atomically(self.path) as f:
            if rows:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)
        return rows

    def _summarise(self, step: int, values: dict[str, float]) -> None:
        with self.writer.as_default(step=step):
            for k, v in values.items():
                self.summary.scalar(k, v)

    def log(self, step: int, row: dict[str, float]) -> None:
        elapsed = time.time() - self.start
        row = {
            "step": step,
            **row,
            "time": round(elapsed, 3),
            "steps_per_s": round((step - self.start_step) / max(elapsed, 1e-9), 1),
        }
        self.recent.append((elapsed, step))
        self._summarise(step, {k: v for k, v in row.items() if k != "step"})
        new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
        if self.fields is None:
            self.fields = list(row)
        with naming(self.path), open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)
        self._print(step, row)

    def recent_rate(self) -> float:
        """Env steps/s over the last ``RECENT`` updates: what the ETA should extrapolate, where the rate
        since the start still carries the first update's compiling."""
        (t0, s0), (t1, s1) = self.recent[0], self.recent[-1]
        return (s1 - s0) / max(t1 - t0, 1e-9)

    def _print(self, step: int, row: dict) -> None:
        now = time.time()
        if not self.tty and now - self.last_print < 10 and step < self.total:
            return
        self.last_print = now
        rate = self.recent_rate()
        eta = max(self.total - step, 0) / rate if rate > 0 else float("nan")
        split = ""
        if "update_s" in row:
            rollout_s, update_s = row["rollout_s"], row["update_s"]
            iteration_s = row.get("iteration_s", rollout_s + update_s)
            split = f"rollout {_duration(rollout_s)} + update {_duration(update_s)} | "
            if iteration_s < rollout_s + update_s:  # --overlap: the two at once, the quicker one waiting
                waits = f"actor waits {_duration(iteration_s - rollout_s)}, learner {_duration(iteration_s - update_s)}"
                split = f"rollout {_duration(rollout_s)} || update {_duration(update_s)} ({waits}) | "
        line = (
            f"[{self.title}] {step:,}/{self.total:,} steps ({100 * step / self.total:.0f}%) | "
            f"return {row['episode_return']:.1f} | length {row['episode_length']:.0f} | {split}"
            f"{rate:,.0f} steps/s | ETA {time.strftime('%H:%M:%S', time.gmtime(eta)) if eta == eta else '?'}"
        )
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        self.writer.flush()
        if self.tty:
            print(file=sys.stderr)
