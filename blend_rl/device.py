"""``device=auto|cpu|cuda|cuda:N``: where a run's model tensors live (networks, losses, optimiser state, the replay
storage, frozen sub-policies and the shaping transform). Environments always step on the CPU.

:func:`resolve_device` turns the config value into a ``torch.device`` once, at the start of a run
(:func:`blend_rl.run.run`), so that everything after it sees a concrete device; ``auto`` is CUDA when torch sees a
GPU and the CPU otherwise. Every code path is the same for both: the CPU test suite runs them with ``device=auto``.
"""

from __future__ import annotations

import torch

DEVICE_CHOICES = "auto, cpu, cuda or cuda:N"


def resolve_device(name: str | torch.device | None) -> torch.device:
    """``auto`` (or None) -> ``cuda`` when available, else ``cpu``; other values are checked and returned.

    Raises:
        ValueError: one line naming the value and the choices (an unknown name, or CUDA without a GPU).
    """
    if isinstance(name, torch.device):
        return name
    value = "auto" if name is None else str(name).strip().lower()
    if value == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(value)
    except (RuntimeError, ValueError):
        raise ValueError(f"device={name!r} is not a device; choose {DEVICE_CHOICES}") from None
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"device={name!r}: only CPU and CUDA devices are supported; choose {DEVICE_CHOICES}")
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(
                f"device={name!r} but torch sees no CUDA GPU (this torch build: {torch.__version__}); "
                f"use device=auto or device=cpu"
            )
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"device={name!r} but torch sees {torch.cuda.device_count()} GPU(s); use device=cuda")
    return device
