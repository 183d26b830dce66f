"""Versioned files: every file format the package writes, saved and read back through one helper.

A :class:`FileFormat` names a format (``name``), the version this code writes (``version``) and the versions it
reads (``reads``). Each file carries the header ``{"format": name, "version": version}``:

* ``torch.save`` dicts (:meth:`FileFormat.save` / :meth:`FileFormat.load`): the header is two keys of the dict; the
  file is written atomically (:func:`blend_rl.run_folder.atomic_torch_save`) and read with ``weights_only=True`` (no
  code is ever unpickled);
* ``.npz`` archives (:meth:`FileFormat.save_npz` / :meth:`FileFormat.load_npz`): the header is two 0-d arrays
  ``format`` and ``version``; written compressed and atomically, read with ``allow_pickle=False``;
* in-memory state dicts (``ProMP.state_dict()``, ``StrokeSkills.state_dict()``): :meth:`FileFormat.header` and
  :meth:`FileFormat.check`.

Files written before this helper carried ``{"format": "<name>.v<N>"}`` (one string) or the header inside a JSON
``meta`` array (npz); both are read as ``(name, N)``, so existing files (the shipped drum policy, skills and
demonstrations under ``data/``) still load.

A file that is not of the format, or of a version this code does not read, is refused with one line naming the
file, what was found, what is read, and what to do (``fix``), raised as the format's own error class (``error``), so
that callers keep catching what they caught before.

The formats (each defined beside its writer): :data:`blend_rl.neural.saved_policy.POLICY_FORMAT` (``policy.pt``),
:data:`blend_rl.neural.checkpoint.CHECKPOINT_FORMAT` and ``BUFFER_FORMAT`` (training checkpoints),
:data:`blend_rl.tabular.store.SUBPOLICY_FORMAT` and ``COMPOSITE_FORMAT`` (tabular Q-tables),
``blend_rl.promp.model`` (a ProMP), ``blend_rl.envs.drumkit.skills`` (stroke skills),
``blend_rl.drum.stroke_demonstrations`` (stroke demonstrations), ``blend_rl.drum.planner_demonstrations``
(planner demonstrations),
``blend_rl.drum.trajopt.setup`` (optimised trajectories) and :data:`blend_rl.neural.gpi.GPI_CRITICS_FORMAT` (a
``gpi_init`` run's successor critics). ``tests/test_versioned.py`` round-trips each.

Generic (base layer): imports only :mod:`blend_rl.run_folder`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from blend_rl.run_folder import atomic_torch_save, atomic_write

_LEGACY = re.compile(r"^(?P<name>.+)\.v(?P<version>\d+)$")
HEADER_KEYS = ("format", "version")


class FormatError(ValueError):
    """A file that is not of the expected format or version (the default error class of a :class:`FileFormat`)."""


def read_header(data: Any) -> tuple[str | None, int | None]:
    """``(name, version)`` of a header mapping: ``{"format": name, "version": n}`` or the older
    ``{"format": "<name>.v<n>"}``; ``(None, None)`` when there is none."""
    if not isinstance(data, Mapping) or not isinstance(data.get("format"), str):
        return None, None
    name, version = data["format"], data.get("version")
    if version is None:
        m = _LEGACY.match(name)
        if m:
            return m["name"], int(m["version"])
        return name, None
    try:
        return name, int(version)
    except (TypeError, ValueError):
        return name, None


@dataclass(frozen=True)
class FileFormat:
    """One versioned file format.

    Attributes:
        name: the format's name, ``blend_rl.<what>`` (the file's ``format`` field).
        version: the version this code writes.
        what: what the file holds, for messages (``"saved neural policy"``).
        fix: what to do about a file that cannot be used (``"retrain it with `python train.py ...`"``).
        reads: the versions this code reads (default: only ``version``).
        error: the exception raised for a file that cannot be used (a subclass of ``Exception`` taking one message).
    """

    name: str
    version: int
    what: str
    fix: str
    reads: tuple[int, ...] = ()
    error: type[Exception] = FormatError

    @property
    def supported(self) -> tuple[int, ...]:
        return self.reads or (self.version,)

    def header(self) -> dict:
        """``{"format": name, "version": version}``: the first keys of every file of this format."""
        return {"format": self.name, "version": self.version}

    def _refuse(self, source, problem: str, fix: str | None = None):
        return self.error(f"{source}: {problem}; {fix or self.fix}")

    def _unreadable(self, path: Path, exc: BaseException, fix: str | None):
        return self.error(f"cannot read {self.what} file {path} ({type(exc).__name__}: {exc}); {fix or self.fix}")

    def check(self, data: Any, source: str | Path, fix: str | None = None, missing: str = "no format field") -> int:
        """The version of ``data`` (a header mapping); raises :attr:`error` when it is not this format or a version
        this code does not read. ``source`` names the file (or object) in the message, ``fix`` overrides
        :attr:`fix`, ``missing`` says what was found when there is no header."""
        name, version = read_header(data)
        if name != self.name:
            found = missing if name is None else f"format {name!r}"
            raise self._refuse(source, f"not a {self.what} file ({found}, {self.name!r} expected)", fix)
        if version not in self.supported:
            reads = ", ".join(str(v) for v in self.supported)
            raise self._refuse(
                source,
                f"{self.what} of format version {version!r}, this code reads version {reads} of {self.name}",
                fix,
            )
        return version

    def _stamped(self, payload: Mapping) -> dict:
        if any(k in payload for k in HEADER_KEYS) and read_header(payload) != (self.name, self.version):
            found = {k: payload.get(k) for k in HEADER_KEYS}
            raise ValueError(f"payload header {found} contradicts the {self.name} version {self.version} header")
        return {**self.header(), **{k: v for k, v in payload.items() if k not in HEADER_KEYS}}

    # ------------------------------------------------------------------------------------------------- torch files

    def save(self, payload: Mapping, path: str | Path) -> Path:
        """Write ``payload`` (tensors and plain values) with the header to ``path``, atomically (``torch.save``)."""
        return atomic_torch_save(self._stamped(payload), path)

    def load(self, path: str | Path, map_location="cpu", fix: str | None = None) -> dict:
        """Read a file written by :meth:`save` (``weights_only=True``) and check its header."""
        import torch

        path = Path(path)
        if not path.is_file():
            raise self._refuse(path, "no such file", fix)
        try:
            data = torch.load(path, map_location=map_location, weights_only=True)
        except Exception as exc:  # truncated zip, garbage, a pickle with code in it
            raise self._unreadable(path, exc, fix) from exc
        self.check(data, path, fix)
        return data

    # --------------------------------------------------------------------------------------------------- npz files

    def save_npz(self, arrays: Mapping[str, Any], path: str | Path) -> Path:
        """Write ``arrays`` and the header (0-d arrays ``format``, ``version``) to ``path``, compressed, atomically."""
        path = Path(path)
        stamped = {k: np.asarray(v) for k, v in self._stamped(arrays).items()}
        with atomic_write(path) as tmp:
            np.savez_compressed(tmp, **stamped)
        return path

    def load_npz(self, path: str | Path, fix: str | None = None) -> dict[str, np.ndarray]:
        """All arrays of a file written by :meth:`save_npz` (``allow_pickle=False``), header checked.

        Older files carried the header as a ``format`` string array or inside a JSON ``meta`` array; both are read.
        """
        import json

        path = Path(path)
        if not path.is_file():
            raise self._refuse(path, "no such file", fix)
        try:
            with np.load(path, allow_pickle=False) as npz:
                data = {k: npz[k] for k in npz.files}
        except Exception as exc:  # BadZipFile, ValueError, OSError, EOFError: all mean a corrupt file
            raise self._unreadable(path, exc, fix) from exc
        if "format" in data:
            header = {k: data[k][()].item() for k in HEADER_KEYS if k in data}
        else:
            try:
                header = json.loads(str(data["meta"][()])) if "meta" in data else None
            except (ValueError, TypeError):
                header = None
        self.check(header, path, fix, missing="no 'format' array, nor a 'meta' array naming one")
        return data
