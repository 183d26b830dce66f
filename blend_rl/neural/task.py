"""How an application plugs into the generic neural loop: a :class:`Task`, registered under a name, chosen by
``cfg.env.kind``.

The generic code (:mod:`blend_rl.neural`, :mod:`blend_rl.experiments.neural`) never imports an application: it asks
:func:`get_task` for the task of ``env.kind``. The kinds ``gym`` and ``taxi_onehot`` are plain gymnasium envs that
:mod:`blend_rl.neural.envs` builds itself; every other kind is a registered task. An application registers its task
by entry-point string, as a gymnasium env id is registered: ``blend_rl/__init__.py`` does
``register_task("drumkit", "blend_rl.drum.task:TASK")``, so neither ``import blend_rl`` nor the loop imports the
application until a run asks for its kind (or a caller registers a :class:`Task` object of its own).

A task is five things, of which only the first two are required:

* ``make_env(env_cfg, options) -> (GymEnv, transforms)``: the TorchRL env of ``cfg.env`` and the env-specific
  transforms that follow it (``options``: extra gymnasium options, e.g. a fixed score to replay a demonstration);
* ``reward_terms(env_cfg) -> names``: the reward terms the env reports, read from ``info[terms_key]``;
* ``make_evaluator(cfg) -> evaluator`` (optional): ``evaluator(policy) -> (figures, video)`` after every return
  evaluation, with ``tag`` (TensorBoard ``eval/<tag>/<figure>``), ``fps`` and ``close()``;
* ``demonstrations(cfg) -> Demonstrations`` (optional): what ``algo.demos`` names, as episodes to replay;
* ``summary(evals) -> dict`` (optional): figures added to ``metrics.json`` ``modes.<mode>`` from the evaluations.

Importing this module is light (no torch): ``import blend_rl`` registers the built-in applications through it.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

__all__ = ["Demonstrations", "Task", "get_task", "register_task", "registered_tasks"]


@dataclass(frozen=True)
class Demonstrations:
    """Demonstrations to replay through a run's own training env (:func:`blend_rl.neural.demo_replay.demo_buffer`).

    ``episodes``: per demonstration, the ``make_env`` options that fix its episode (e.g. ``{"score": notes}``) and
    its actions ``(T, action_dim)``; ``source``: where they came from (named by messages); ``remake``: the command
    that remakes them when the run's env settings no longer fit them.
    """

    episodes: Sequence[tuple[dict[str, Any], Any]]
    source: str
    remake: str


@dataclass(frozen=True)
class Task:
    """An application's part of a neural run (see the module docstring)."""

    name: str
    make_env: Callable[[Any, Any], tuple[Any, list]]
    reward_terms: Callable[[Any], tuple[str, ...]]
    terms_key: str = "reward_terms"
    make_evaluator: Callable[[Any], Any] | None = None
    demonstrations: Callable[[Any], Demonstrations] | None = None
    summary: Callable[[list[dict]], dict] | None = None


_TASKS: dict[str, Task | str] = {}


def register_task(name: str, task: Task | str) -> None:
    """Register ``task`` (a :class:`Task`, or ``"module:attribute"`` naming one, imported on first use) as
    ``env.kind=<name>``; registering a name again replaces it."""
    if not isinstance(task, (Task, str)) or (isinstance(task, str) and ":" not in task):
        raise TypeError(f"register_task({name!r}, ...) takes a Task or a 'module:attribute' string; got {task!r}")
    _TASKS[name] = task


def registered_tasks() -> list[str]:
    """The registered task names, sorted."""
    return sorted(_TASKS)


def get_task(name: str) -> Task | None:
    """The task registered as ``name`` (imported now if it was registered by string), or None."""
    task = _TASKS.get(name)
    if isinstance(task, str):
        module, _, attr = task.partition(":")
        task = getattr(importlib.import_module(module), attr)
        if not isinstance(task, Task):
            raise TypeError(f"{_TASKS[name]!r}, registered as task {name!r}, is a {type(task).__name__}, not a Task")
        _TASKS[name] = task
    return task
