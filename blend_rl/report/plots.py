"""The report's figures: learning curves, validation-F1 curves and the Taxi greedy-policy maps (PNG).

Matplotlib is imported inside the plotting functions only, so reading and aggregating runs stays light.
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

import numpy as np

from blend_rl.curves import threshold
from blend_rl.report.collect import Run
from blend_rl.report.modes import base_mode, is_zero_shot
from blend_rl.run_folder import atomic_write

ZOOM_BELOW, ZOOM_ABOVE = 250.0, 10.0  # zoomed curve panel: y in [optimal - 250, optimal + 10]
LOCATIONS = {"R": 0, "G": 1, "Y": 2, "B": 3}
LOCATION_CELLS = ((0, 0), (0, 4), (4, 0), (4, 3))
IN_TAXI = 4
_COLORS = {
    "none": "tab:gray",
    "value": "tab:blue",
    "value_corrected": "tab:orange",
    "log_policy": "tab:green",
    "advantage": "tab:olive",
    "q_init": "tab:red",
    "gpi_init": "tab:cyan",
    "q_sum": "tab:purple",
    "max_q": "tab:pink",
    "gpi": "tab:brown",
}


def _style(mode: str) -> tuple:
    """``(line style, colour)``: zero-shot modes dotted, a variant (``value[0,1]``) dash-dotted in its mode's colour."""
    ls = "-." if mode != base_mode(mode) else ":" if is_zero_shot(mode) else "-"
    return ls, _COLORS.get(mode, _COLORS.get(base_mode(mode)))


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", name)


def plot_curves(group: dict, path) -> Path:
    """Mean return per mode vs x with a 95 % bootstrap band: full range (symlog) and zoom near the optimum."""
    from matplotlib.figure import Figure

    path = Path(path)
    opt = group["optimal_return"]
    if opt is None:
        return _plot_curves_unknown_optimum(group, path)
    thr = threshold(opt, 0.99)
    fig = Figure(figsize=(12, 5.0), layout="constrained")
    axes = fig.subplots(1, 2)
    for ax, zoom in zip(axes, (False, True), strict=True):
        drawn = {}
        for mode, c in group["curves"].items():
            same = next(
                (
                    m
                    for m, (x, y) in drawn.items()
                    if np.array_equal(x, c["x"]) and np.allclose(y, c["mean"], rtol=0, atol=1e-9)
                ),
                None,
            )
            drawn[mode] = (c["x"], c["mean"])
            style, color = _style(mode)
            style = (0, (4, 3)) if same else style
            ax.plot(c["x"], c["mean"], ls=style, color=color, lw=1.8, label=f"{mode} (= {same})" if same else mode)
            if np.all(np.isfinite(c["lo"])):
                ax.fill_between(c["x"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
        ax.axhline(opt, color="k", ls="--", lw=1, label=f"optimal ({opt:.2f})")
        ax.axhline(thr, color="0.45", ls="--", lw=1, label=f"99 % threshold ({thr:.2f})")
        ax.set_xlabel(group["x_unit"])
        ax.grid(alpha=0.3)
        if zoom:
            ax.set_ylim(opt - ZOOM_BELOW, opt + ZOOM_ABOVE)
            ax.set_title(f"zoom: y clipped to [optimal − {ZOOM_BELOW:.0f}, optimal + {ZOOM_ABOVE:.0f}]")
        else:
            ax.set_yscale("symlog", linthresh=10)
            top = max(
                max(
                    float(np.max(c["hi"] if np.all(np.isfinite(c["hi"])) else c["mean"]))
                    for c in group["curves"].values()
                ),
                opt,
            )
            ax.set_ylim(top=top + 0.5 * abs(top) + 10)
            ax.set_title("full range (symlog y, linear in [−10, 10])")
            ax.set_ylabel("expected return (greedy policy)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=min(len(labels), 7), fontsize=9)
    subs = f", sub-policies {group['subpolicy_setting']}" if group.get("subpolicy_setting") else ""
    fig.suptitle(f"{group['algo']} on {group['env']}{subs}: mean over {group['n_rows']} run(s), 95 % bootstrap band")
    with atomic_write(path) as tmp:  # whole or absent (a full disk leaves no cut PNG)
        fig.savefig(tmp, dpi=110)
    return path


def _plot_curves_unknown_optimum(group: dict, path: Path) -> Path:
    """One linear panel, y range from the data, no optimal line (neural runs: the optimum is unknown)."""
    return _plot_mean_curves(
        group,
        group["curves"],
        path,
        "mean evaluation return (deterministic policy)",
        "mean over seeds, 95 % bootstrap band (optimum unknown)",
    )


def plot_f1_curves(group: dict, path) -> Path:
    """Drumming groups: mean validation onset F1 per mode vs frames with a 95 % bootstrap band."""
    return _plot_mean_curves(
        group,
        group["f1_curves"],
        Path(path),
        "validation onset F1 (deterministic policy)",
        "validation onset F1, mean over seeds, 95 % bootstrap band",
        ylim=(0.0, 1.0),
        levels=group.get("f1_levels", ()),
    )


def _plot_mean_curves(group: dict, curves: dict, path: Path, ylabel: str, title: str, *, ylim=None, levels=()) -> Path:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(9, 5.0), layout="constrained")
    ax = fig.subplots()
    lows, highs = [], []
    for mode, c in curves.items():
        style, color = _style(mode)
        n = c["runs"].shape[0]
        ax.plot(
            c["x"],
            c["mean"],
            ls=style,
            color=color,
            lw=1.8,
            label=f"{mode} ({n} seed{'s' if n != 1 else ''})",
        )
        band = np.all(np.isfinite(c["lo"]))
        if band:
            ax.fill_between(c["x"], c["lo"], c["hi"], color=color, alpha=0.2, lw=0)
        lows.append(float(np.min(c["lo"] if band else c["mean"])))
        highs.append(float(np.max(c["hi"] if band else c["mean"])))
    for level in levels:
        ax.axhline(level, color="0.45", ls="--", lw=1)
    if ylim is not None:
        ax.set_ylim(*ylim)
    elif lows:
        lo, hi = min(lows), max(highs)
        pad = 0.05 * (hi - lo) if hi > lo else max(1.0, 0.05 * abs(hi))
        ax.set_ylim(lo - pad, hi + pad)
    ax.set_xlabel(group["x_unit"])
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9)
    fig.suptitle(f"{group['algo']} on {group['env']}: {title}")
    with atomic_write(path) as tmp:  # whole or absent (a full disk leaves no cut PNG)
        fig.savefig(tmp, dpi=110)
    return path


def _map_walls():
    """``{(row, col, action)}`` moves blocked by the Taxi-v4 map (interior walls and the grid's edge)."""
    from gymnasium.envs.toy_text.taxi import MAP

    blocked = set()
    for r in range(5):
        line = MAP[r + 1]
        for c in range(5):
            if r == 4:
                blocked.add((r, c, 0))
            if r == 0:
                blocked.add((r, c, 1))
            if c == 4 or line[2 * c + 2] == "|":
                blocked.add((r, c, 2))
            if c == 0 or line[2 * c] == "|":
                blocked.add((r, c, 3))
    return blocked


@lru_cache(maxsize=1)
def _illegal_table():
    """``(S, A)`` bool: pick-up/drop-off that Taxi-v4 punishes as illegal (from the exact model)."""
    from blend_rl.envs.taxi import build_taxi_model

    model = build_taxi_model(1.0)
    return (model.terms["illegal"][:, :, 0] != 0).numpy()


def _policy_tables(run: Run):
    """``[(label, (S, A) Q-table, return or None)]``: sub-policies, their Q-sum and the blended composite."""

    from blend_rl.tabular.store import COMPOSITE_FILE, SUBPOLICY_FILE, SUBPOLICY_FORMAT, load_composite

    run_dir = run.run_dir
    tables, missing = [], []
    sub_ret = (run.subpolicies or {}).get("returns", {})
    modes = run.modes
    if (run_dir / SUBPOLICY_FILE).is_file():
        data = SUBPOLICY_FORMAT.load(run_dir / SUBPOLICY_FILE)
        q = data["q"].double()
        for name, qi in zip(data["names"], q, strict=True):
            tables.append((f"sub-policy '{name}'", qi.numpy(), sub_ret.get(name, {}).get("full_reward")))
        tables.append(("naive Q-average (q_sum)", q.sum(0).numpy(), modes.get("q_sum", {}).get("final_return")))
    else:
        missing.append(f"no {SUBPOLICY_FILE}")
    if (run_dir / COMPOSITE_FILE).is_file():
        comp = load_composite(run_dir)
        for mode in ("value", "value_corrected"):
            if mode in comp:
                tables.append(
                    (f"blended ({mode})", comp[mode].double().numpy(), modes.get(mode, {}).get("final_return"))
                )
                break
        else:
            missing.append("no value / value_corrected composite")
    else:
        missing.append(f"no {COMPOSITE_FILE}")
    return tables, missing


def plot_policy_map(run: Run, path, passenger: str = "R", destination: str = "B") -> tuple[Path | None, list]:
    """Greedy action per taxi cell for one passenger location (``R``/``G``/``Y``/``B``/``taxi``) and destination.

    One panel per sub-policy, the Q-sum and the blended policy; red arrows drive into a wall, orange letters are
    illegal pick-ups/drop-offs. Returns ``(path or None if there is nothing to draw, problems)``.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Rectangle

    from blend_rl.envs.taxi import encode_state

    pas = IN_TAXI if passenger == "taxi" else LOCATIONS[passenger]
    dest = LOCATIONS[destination]
    tables, missing = _policy_tables(run)
    if not tables:
        return None, missing
    blocked = _map_walls()
    illegal = _illegal_table()
    from gymnasium.envs.toy_text.taxi import MAP

    n = len(tables)
    fig = Figure(figsize=(3.1 * n + 0.4, 4.4), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, n))
    arrow = {0: (0, 1), 1: (0, -1), 2: (1, 0), 3: (-1, 0)}  # (dx, dy) in data coords, y grows downwards
    loc_colors = ("#e41a1c", "#4daf4a", "#d4b000", "#377eb8")
    for ax, (label, q, ret) in zip(axes, tables, strict=True):
        ax.set_xlim(-0.05, 5.05)
        ax.set_ylim(5.05, -0.05)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
        for i, ((r, c), name) in enumerate(zip(LOCATION_CELLS, LOCATIONS, strict=True)):
            ax.add_patch(Rectangle((c, r), 1, 1, color=loc_colors[i], alpha=0.18, lw=0))
            ax.text(c + 0.06, r + 0.08, name, fontsize=8, color=loc_colors[i], va="top", ha="left", fontweight="bold")
        if pas != IN_TAXI:
            r, c = LOCATION_CELLS[pas]
            ax.add_patch(Rectangle((c + 0.04, r + 0.04), 0.92, 0.92, fill=False, ec="magenta", lw=2, ls="--"))
        r, c = LOCATION_CELLS[dest]
        ax.add_patch(Rectangle((c + 0.08, r + 0.08), 0.84, 0.84, fill=False, ec="green", lw=2))
        for k in range(1, 5):
            ax.plot([k, k], [0, 5], color="0.85", lw=0.6)
            ax.plot([0, 5], [k, k], color="0.85", lw=0.6)
        ax.add_patch(Rectangle((0, 0), 5, 5, fill=False, ec="k", lw=3))
        for r in range(5):
            for c in range(4):
                if MAP[r + 1][2 * c + 2] == "|":
                    ax.plot([c + 1, c + 1], [r, r + 1], color="k", lw=3, solid_capstyle="butt")
        n_wall = n_illegal = 0
        for r in range(5):
            for c in range(5):
                s = encode_state(r, c, pas, dest)
                a = int(np.argmax(q[s]))
                if a in arrow:
                    bad = (r, c, a) in blocked
                    n_wall += bad
                    dx, dy = arrow[a]
                    color = "red" if bad else "k"
                    ax.annotate(
                        "",
                        xy=(c + 0.5 + 0.3 * dx, r + 0.5 + 0.3 * dy),
                        xytext=(c + 0.5 - 0.3 * dx, r + 0.5 - 0.3 * dy),
                        arrowprops={"arrowstyle": "-|>", "color": color, "lw": 2.2 if bad else 1.5},
                    )
                else:
                    bad = bool(illegal[s, a])
                    n_illegal += bad
                    ax.text(
                        c + 0.5,
                        r + 0.5,
                        "P" if a == 4 else "D",
                        ha="center",
                        va="center",
                        fontsize=13,
                        fontweight="bold",
                        color="darkorange" if bad else "k",
                    )
        title = label if ret is None else f"{label}\nreturn {ret:.1f}"
        ax.set_title(f"{title}\n{n_wall} into a wall, {n_illegal} illegal P/D", fontsize=9)
    where = "in the taxi" if pas == IN_TAXI else f"at {passenger}"
    fig.suptitle(f"{run.algo} on {run.env}, seed {run.seed}: greedy action per taxi cell", fontsize=11)
    fig.supxlabel(
        f"passenger {where} (dashed magenta), destination {destination} (green); P/D = pick-up/drop-off; "
        f"red = drives into a wall, orange = illegal pick-up/drop-off",
        fontsize=9,
    )
    path = Path(path)
    with atomic_write(path) as tmp:  # whole or absent (a full disk leaves no cut PNG)
        fig.savefig(tmp, dpi=110)
    return path, missing
