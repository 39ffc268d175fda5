"""Where a run's numbers go: TensorBoard (x-axis = env steps), progress.csv, a live progress line."""

from __future__ import annotations

import csv
import os
import sys
import time

import tensorflow as tf

PROGRESS = "progress.csv"
WALL_CLOCK = ("time", "steps_per_s")


class Logger:
    def __init__(self, run_dir: str, total_steps: int, title: str, resume_step: int | None = None):
        self.path = os.path.join(run_dir, PROGRESS)
        self.total, self.title = total_steps, title
        if resume_step is not None:
            self._drop_rows_after(resume_step)
        self.writer = tf.summary.create_file_writer(os.path.join(run_dir, "tb"))
        self.fields: list[str] | None = None
        self.start, self.start_step, self.last_print = time.time(), resume_step or 0, 0.0
        self.tty = sys.stderr.isatty()

    def _drop_rows_after(self, step: int) -> None:
        """Rows logged after the checkpoint belong to work that is redone: keep the curve continuous."""
        if not os.path.exists(self.path):
            return
        with open(self.path) as f:
            rows = list(csv.DictReader(f))
        with open(self.path, "w", newline="") as f:
            if rows:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(r for r in rows if int(r["step"]) <= step)

    def log(self, step: int, row: dict[str, float]) -> None:
        elapsed = time.time() - self.start
        row = {
            "step": step,
            **row,
            "time": round(elapsed, 3),
            "steps_per_s": round((step - self.start_step) / max(elapsed, 1e-9), 1),
        }
        with self.writer.as_default(step=step):
            for k, v in row.items():
                if k != "step":
                    tf.summary.scalar(k, v)
        new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
        if self.fields is None:
            self.fields = list(row)
        with open(self.path, "a", newline="") as f:
            w = csv.DictWriter(f, fieldnames=self.fields, extrasaction="ignore")
            if new:
                w.writeheader()
            w.writerow(row)
        self._print(step, row)

    def _print(self, step: int, row: dict) -> None:
        now = time.time()
        if not self.tty and now - self.last_print < 10 and step < self.total:
            return
        self.last_print = now
        rate = row["steps_per_s"]
        eta = max(self.total - step, 0) / rate if rate > 0 else float("nan")
        line = (
            f"[{self.title}] {step:,}/{self.total:,} steps ({100 * step / self.total:.0f}%) | "
            f"return {row['episode_return']:.1f} | length {row['episode_length']:.0f} | "
            f"{rate:,.0f} steps/s | ETA {time.strftime('%H:%M:%S', time.gmtime(eta)) if eta == eta else '?'}"
        )
        print(("\r" + line) if self.tty else line, end="" if self.tty else "\n", file=sys.stderr, flush=True)

    def close(self) -> None:
        self.writer.flush()
        if self.tty:
            print(file=sys.stderr)
