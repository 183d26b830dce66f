"""Entry point behind ``train.py``: validate the config, claim the run folder, dispatch to the experiment.

The run folder belongs to one run (:mod:`blend_rl.run_folder`): a fresh run into a folder that holds a run is
refused (``overwrite=true`` moves the old run aside), a lock keeps a second process out, and a run that fails is
marked ``FAILED``. ``resume=<run>`` continues that run in its own folder with its own saved config; only the budget
may change (:func:`resume_config`).
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import traceback
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf

from blend_rl import run_folder as rf
from blend_rl.cli import release_ctrl_c
from blend_rl.errors import BlendError  # noqa: F401  (re-exported: `from blend_rl.run import BlendError`)
from blend_rl.resume import (  # noqa: F401  (re-exported: the resume rule lives in blend_rl.resume)
    BUDGET_KEYS,
    FREE_KEYS,
    _leaves,
    _select,
    config_differences,
    free_key,
    load_saved_config,
    saved_config_path,
)
from blend_rl.validate import validate_config

log = logging.getLogger(__name__)


#: Experiments that continue a run; the others refuse ``resume=``.
RESUMABLE = ("taxi_blend", "neural", "neural_blend")
#: Errors of a resumed session that refuse the resume (the run itself stays as it was, not FAILED).
_REFUSALS = ("CheckpointError", "PolicyError", "SubPolicyError")


def _experiments():
    # Imported lazily so that `train.py --help` and config errors stay fast.
    from blend_rl.experiments import neural, neural_blend
    from blend_rl.experiments.drum_trajopt import run_drum_trajopt
    from blend_rl.experiments.drum_trajopt import summary_table as drum_summary_table
    from blend_rl.experiments.taxi_blend import run_taxi_blend, summary_table

    return {
        "taxi_blend": (run_taxi_blend, summary_table),
        "neural": (neural.run_neural, neural.summary_table),
        "neural_blend": (neural_blend.run_neural_blend, neural_blend.summary_table),
        "drum_trajopt": (run_drum_trajopt, drum_summary_table),
    }


def run_dir_from_hydra() -> Path:
    from hydra.core.hydra_config import HydraConfig

    return Path(HydraConfig.get().runtime.output_dir)


def _hydra_overrides() -> tuple[list[str], dict]:
    """The command line's overrides and the config-group choices of this Hydra job."""
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    return list(hc.overrides.task), dict(hc.runtime.choices)


# ------------------------------------------------------------------------------------------------------ resume


def _touched(given: list[str], saved_choices: dict) -> list[str]:
    """Config paths that the command-line overrides ``given`` set (``""``: all of it, for ``experiment=``)."""
    paths = []
    for o in given:
        key, _, value = o.lstrip("+~").partition("=")
        if key.startswith("hydra") or key in ("resume", "overwrite"):
            continue
        if "/" in key or key in saved_choices or key == "experiment":  # a config group
            if saved_choices.get(key) == value:
                continue  # the run's own choice: nothing changes
            paths.append("" if key == "experiment" else key.replace("/", "."))
        else:
            paths.append(key)
    return paths


def resume_config(
    cfg: DictConfig, run_dir: str | Path, given: list[str] | None = None, choices: dict | None = None
) -> DictConfig:
    """The config that ``resume=<run_dir>`` continues with: the run's saved one, with a new budget if given.

    Args:
        cfg: the composed config of this session.
        given: the command line's overrides (Hydra); None (a direct :func:`run` call): every key of ``cfg`` counts
            as given.
        choices: this session's config-group choices (unused keys are fine).

    Raises:
        BlendError: naming every key that differs from the saved config and both values, when anything other than
            :data:`BUDGET_KEYS` and :data:`FREE_KEYS` would change.
    """
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise BlendError(
            f"resume={run_dir}: no such run folder; give the folder that train.py printed as "
            f"`run folder:` (outputs/<experiment>/<env>/seed<k>_<date>_<time>)"
        )
    saved = load_saved_config(run_dir)
    saved_c = OmegaConf.to_container(saved, resolve=True)
    current = OmegaConf.to_container(cfg, resolve=True)
    saved_choices = {}
    hydra_yaml = run_dir / rf.HYDRA_DIR / "hydra.yaml"
    if given is not None and hydra_yaml.is_file():
        import yaml

        try:
            saved_choices = dict(yaml.safe_load(hydra_yaml.read_text())["hydra"]["runtime"]["choices"])
        except Exception:
            saved_choices = {}
    paths = [""] if given is None else _touched(given, {**(choices or {}), **saved_choices})
    diff = config_differences(saved_c, current, paths)
    if diff:
        from blend_rl.neural.checkpoint import _original_overrides

        who = lambda c: f"algo={_select(c, 'algo.name')} env={_select(c, 'env.name')}"  # noqa: E731
        named = {k for k, _, _ in diff}
        head = f"it is {who(saved_c)}, this run is {who(current)}; " if named & {"algo.name", "env.name"} else ""
        shown = "; ".join(f"{k}: {s!r} there, {c!r} here" for k, s, c in diff[:6])
        more = f"; and {len(diff) - 6} more" if len(diff) > 6 else ""
        raise BlendError(
            f"resume={run_dir}: that run does not fit this one ({head}{shown}{more}). Only the budget "
            f"({', '.join(BUDGET_KEYS)}) may change when a run is resumed. Resume it with its own options: "
            f"`python train.py {_original_overrides(run_dir)}resume={run_dir}` (or just `python train.py "
            f"resume={run_dir}`, which reads them from its saved config), or start a new run in another folder."
        )
    effective = saved
    for key, value in _leaves(current, "").items():
        if free_key(key) and (given is None or any(not p or key == p or key.startswith(p + ".") for p in paths)):
            OmegaConf.update(effective, key, value, force_add=True)
    OmegaConf.update(effective, "resume", str(run_dir), force_add=True)
    OmegaConf.update(effective, "overwrite", False, force_add=True)
    name = effective.get("runner")
    if name not in RESUMABLE:
        raise BlendError(
            f"resume={run_dir}: runner={name} cannot be resumed (it writes no checkpoints: "
            f"one trajectory optimisation); start it again into a new folder. Resumable: "
            f"{list(RESUMABLE)}"
        )
    return effective


# ------------------------------------------------------------------------------------------------ console tee


class _Tee:
    """A text stream that writes to ``stream`` and to the run's ``train.log`` (progress-bar redraws left out)."""

    def __init__(self, stream, file):
        self._stream, self._file = stream, file

    def write(self, s):
        n = self._stream.write(s)
        if self._file is not None and "\r" not in s:
            try:
                self._file.write(s)
                self._file.flush()
            except (OSError, ValueError):  # a full disk must not stop the console
                self._file = None
        return n

    def flush(self):
        self._stream.flush()

    def __getattr__(self, name):
        return getattr(self._stream, name)


# --------------------------------------------------------------------------------------------------------- run


def run(cfg: DictConfig, run_dir: str | Path | None = None) -> dict:
    """Run the experiment ``cfg.runner`` into ``run_dir`` (default: Hydra's run folder).

    With ``cfg.resume`` the run goes on in that folder. Returns the experiment's metrics (also written to
    ``<run>/metrics.json``). SIGTERM stops the job after its running stage saved (exit 0, resumable); Ctrl-C does
    the same and then exits 130.
    """
    hydra_mode = run_dir is None
    out_dir = run_dir_from_hydra() if hydra_mode else Path(run_dir)
    staged = rf.staged_hydra_dir(out_dir) if hydra_mode else None
    try:
        validate_config(cfg)  # every range / key / file check that needs no work (train.py ran it already)
        experiments = _experiments()
        release_ctrl_c()  # the heavy imports are loaded: a Ctrl-C that train.py held during its start-up stops here
        if cfg.runner not in experiments:
            raise BlendError(f"unknown runner {cfg.runner!r}; valid: {sorted(experiments)}")
        if cfg.threads < 1:
            raise BlendError(f"threads must be >= 1 (got {cfg.threads})")
        from blend_rl.device import resolve_device

        try:
            device = resolve_device(cfg.get("device"))
        except ValueError as exc:
            raise BlendError(str(exc)) from exc
        if "device" in cfg:
            cfg.device = str(device)  # device=auto resolved once: everything after this sees cpu or cuda
        algo = cfg.get("algo")
        if algo is not None and algo.get("cudagraphs", False) and device.type != "cuda":
            raise BlendError(
                f"algo.cudagraphs=true captures the update's GPU kernels: it needs device=cuda (or "
                f"device=auto on a machine with a GPU); this run's device is {device}"
            )
        resume = cfg.get("resume")
        if not resume and _requeued_into_own_run(out_dir):
            # A requeued Slurm job (preemption, or a timeout with max_num_timeout > 0) starts again with its
            # original command line into its original folder: continue the run its earlier attempt began there.
            log.warning(
                "this Slurm job was requeued (SLURM_RESTART_COUNT=%s) into %s, which holds its earlier "
                "attempt: resuming it",
                os.environ["SLURM_RESTART_COUNT"],
                out_dir,
            )
            cfg = resume_config(cfg, out_dir)
            resume = str(out_dir)
        if resume:
            given, choices = _hydra_overrides() if hydra_mode else (None, None)
            cfg = resume_config(cfg, resume, given, choices)
            folder = Path(resume)
        else:
            folder = out_dir
        lock = _claim(cfg, folder, fresh=not resume, staged=staged)
    except (BlendError, rf.RunFolderError, OSError) as exc:
        _discard_staging(staged, out_dir)
        if isinstance(exc, OSError):
            line = rf.disk_error_line(exc)
            if line is None:
                raise
            raise BlendError(line) from exc
        if isinstance(exc, BlendError):
            raise
        raise BlendError(str(exc)) from exc
    try:
        return _run_claimed(cfg, folder, experiments, resumed=bool(resume), staged=staged, out_dir=out_dir)
    finally:
        lock.release()


def _requeued_into_own_run(folder: Path) -> bool:
    """Whether this process is a requeued Slurm job whose folder holds a run of train.py (its earlier attempt)."""
    try:
        restarts = int(os.environ.get("SLURM_RESTART_COUNT", "0"))
    except ValueError:
        return False
    return restarts > 0 and bool(rf.run_files(folder)) and (folder / rf.HYDRA_DIR / "config.yaml").is_file()


def _discard_staging(staged: Path | None, out_dir: Path) -> None:
    """A refused job: remove Hydra's staging folder of this process (and the new run folder, if that is all)."""
    import shutil

    if staged is not None:
        shutil.rmtree(staged, ignore_errors=True)
        rf.remove_if_only_hydra(out_dir)


def _claim(cfg: DictConfig, folder: Path, *, fresh: bool, staged: Path | None) -> rf.FolderLock:
    """Lock ``folder``; a fresh run refuses (or, with ``overwrite``, moves aside) a run already there."""
    lock = rf.FolderLock(folder).acquire()
    try:
        held = rf.run_files(folder) if fresh else []
        if held:
            if not cfg.get("overwrite", False):
                raise rf.RunFolderError(
                    f"{folder} already holds a run ({', '.join(held)}); a fresh run there would mix its files with "
                    f"that one. Continue it with `python train.py resume={folder}`, choose another folder "
                    f"(hydra.run.dir=...), or pass overwrite=true to move the old run aside to {folder}.old-<k>"
                )
            lock.release()
            old = rf.move_aside(folder)
            folder.mkdir(parents=True)
            if staged is not None and (old / staged.name).is_dir():
                (old / staged.name).rename(folder / staged.name)
            print(f"overwrite=true: moved the run that was in {folder} to {old}", file=sys.stderr)
            lock = rf.FolderLock(folder).acquire()
        removed = rf.clean_temporary_files(folder)
        if removed:
            log.warning(
                "removed %d temporary file(s) of an interrupted write in %s: %s",
                len(removed),
                folder,
                ", ".join(str(p.relative_to(folder)) for p in removed[:5]),
            )
    except BaseException:
        lock.release()
        raise
    return lock


def _run_claimed(
    cfg: DictConfig, folder: Path, experiments: dict, *, resumed: bool, staged: Path | None, out_dir: Path
) -> dict:
    if resumed:
        session = rf.next_resume_dir(folder)
        log_path = session / rf.LOG_FILE
    else:
        session = folder / rf.HYDRA_DIR
        log_path = folder / rf.LOG_FILE
    rf.settle_hydra_files(staged, session, log_path)
    if staged is not None and out_dir.resolve() != folder.resolve():
        rf.remove_if_only_hydra(out_dir)  # the new folder Hydra made for a resumed session
    if resumed or staged is None:  # the config this session runs with (a resumed one: the run's own, as data)
        rf.atomic_write_text(session / "config.yaml", OmegaConf.to_yaml(cfg, resolve=False))
    if not resumed:
        rf.clear_failed(folder)
    torch.set_num_threads(int(cfg.threads))
    torch.manual_seed(int(cfg.seed))
    runner, table = experiments[cfg.runner]
    log_file = open(log_path, "a", buffering=1)
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = _Tee(sys.stdout, log_file), _Tee(sys.stderr, log_file)
    try:
        with rf.stop_signals() as stop:
            try:
                metrics = runner(cfg, folder)
            except Exception as exc:
                line = rf.disk_error_line(exc) if isinstance(exc, OSError) else None
                refusal = resumed and type(exc).__name__ in _REFUSALS
                text = line or str(exc)
                if line is None and not isinstance(exc, (ValueError, BlendError)):
                    text = "".join(traceback.format_exception(exc))
                _log_line(log_file, f"error: {text}")
                if not refusal:
                    rf.mark_failed(folder, f"error: {text}")
                if line is not None:
                    raise BlendError(line) from exc
                if isinstance(exc, ValueError):  # input errors from the library carry their fix in the message
                    raise BlendError(str(exc)) from exc
                raise
            signum = stop.signum
        rf.clear_failed(folder)
        print(f"\nrun folder: {folder.resolve()}")
        print(table(metrics))
        if signum is not None:
            name = "Ctrl-C" if signum == signal.SIGINT else signal.Signals(signum).name
            print(
                f"{name}: stopped; what was done is saved in {folder.resolve()}; continue with "
                f"`python train.py resume={folder.resolve()}`",
                file=sys.stderr,
            )
            if signum == signal.SIGINT:
                raise SystemExit(130)
        return metrics
    finally:
        sys.stdout, sys.stderr = streams
        log_file.close()


def _log_line(f, text: str) -> None:
    try:
        f.write(text.rstrip() + "\n")
        f.flush()
    except (OSError, ValueError):
        pass
