"""How a config value is read and shown in a one-line refusal: shared by the checks that need no work.

:func:`raw` reads ``node[key]`` without resolving interpolations that cannot resolve yet; :func:`show` writes a
value as it is typed on the command line (``true``, ``null``, ``[a, b]``). No torch.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf


def raw(node: DictConfig, key: str) -> Any:
    """``node[key]`` without resolving interpolations that cannot resolve yet (``${hydra:...}`` off Hydra)."""
    try:
        return node[key]
    except Exception:  # noqa: BLE001
        return None


def show(value: Any) -> str:
    if OmegaConf.is_config(value):
        value = OmegaConf.to_container(value, resolve=False)
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ", ".join(show(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}: {show(v)}" for k, v in value.items()) + "}"
    return "null" if value is None else str(value)
