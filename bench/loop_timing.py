"""Timing the real training loop in a benchmark: :func:`timed_train`, and the sinks it hands the loop.

A benchmark times the loop's own work (collection, replay, updates); writing TensorBoard events and checkpoints
is measured by nothing here, so both go to sinks that do nothing (and never write a file).
"""

from __future__ import annotations

import time


class NullLogger:
    """Accepts what :class:`blend_rl.logging.Logger` accepts from the loop, and drops it."""

    def scalar(self, *args, **kwargs):
        pass

    def video(self, *args, **kwargs):
        pass


class NullCheckpointer:
    """A checkpointer that is never due and saves nothing."""

    last_path = None

    def due(self, frames, last):
        return False

    def save(self, state):
        return None


def timed_train(cfg, state, collector, eval_env, *, start_frame: int = 0) -> tuple[float, float]:
    """Run :func:`blend_rl.neural.loop.train` to ``cfg.algo.frames``; frames per wall-clock second and per CPU-second
    from the first update at or past ``start_frame`` to the last update (the final evaluation is not timed).

    Closes the collector and the eval env."""
    from blend_rl.neural.loop import train

    marks: dict[str, tuple[float, float, int]] = {}

    def on_update(st, out):
        now = (time.perf_counter(), time.process_time(), st.frames)
        if "start" not in marks and st.frames >= start_frame:
            marks["start"] = now
        marks["end"] = now

    try:
        train(
            cfg,
            state,
            collector=collector,
            eval_env=eval_env,
            logger=NullLogger(),
            checkpointer=NullCheckpointer(),
            on_update=on_update,
        )
    finally:
        collector.shutdown()
        eval_env.close()
    (t0, c0, f0), (t1, c1, f1) = marks["start"], marks["end"]
    return (f1 - f0) / (t1 - t0), (f1 - f0) / (c1 - c0)
