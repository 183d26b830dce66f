"""Fit the per-pad stroke ProMPs (thesis Chapter 6: 3 ProMPs per drum pad) from scripted demonstrations.

One ProMP per pad and style (soft, medium, loud, in the demonstrations' style order) over the joint
positions of the stroke window ``[onset - pre_s, onset + post_s]``, phase 0..1 over the window (the
convention of :mod:`blend_rl.envs.drumkit.skills`). ``Sigma_y = 0`` by default, the thesis's ``lim Sigma_y -> 0``;
``cov_reg`` keeps the marginals well conditioned.

Defaults (measured on the shipped data, 10 demos per style, 7-DoF):

* ``n_basis = 15``: the mean trajectory matches the demo mean to ~4 mrad RMS. The largest error (~0.04 rad,
  wrist J6 of loud strokes) is at the impact sample itself, where the stick's rebound puts a kink into the
  joint trajectories that a smooth basis rounds off; it shrinks only slowly with more basis functions
  (0.022 rad at 20, 0.013 at 30), while the file grows with ``(7 n_basis)^2``.
* ``cov_reg = 1e-4`` rad^2 (a marginal std floor of ~6 mrad): maximises the leave-one-out log-density of
  held-out demonstrations (1e-5: 12.7, 1e-4: 17.5, 1e-3: 16.4 nats per step) and still tells the styles
  of a pad apart; smaller values make held-out demos of the same style look like outliers.

CLI::

    python -m blend_rl.drum.fit_skills --demos data/drum/demos.npz --out data/drum/skills.pt

writes the skills (:meth:`StrokeSkills.save`) and a JSON sidecar ``skills.fit.json`` with the settings and fit
diagnostics (``styles`` there names the style of each ProMP index; StrokeSkills itself stores no style names).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from blend_rl.drum.stroke_demonstrations import DemoDataError, Demonstrations, load_demonstrations
from blend_rl.envs.drumkit.skills import StrokeSkills
from blend_rl.promp import ProMP

__all__ = ["DEFAULT_COV_REG", "DEFAULT_N_BASIS", "fit_report", "fit_stroke_skills", "main"]

DEFAULT_N_BASIS = 15
DEFAULT_COV_REG = 1e-4


def fit_stroke_skills(
    demos: Demonstrations | str | os.PathLike[str],
    n_basis: int = DEFAULT_N_BASIS,
    ridge: float = 1e-12,
    cov_reg: float = DEFAULT_COV_REG,
    sigma_y: Any = 0.0,
    with_velocities: bool = False,
    width: float | None = None,
    pads: Sequence[str] | None = None,
    styles: Sequence[str] | None = None,
) -> StrokeSkills:
    """One ProMP per pad and style from ``demos`` (a :class:`Demonstrations` or a path to its ``.npz``).

    Args:
        demos: demonstrations (at least 2 per style).
        n_basis, width, ridge, cov_reg, sigma_y: passed to :meth:`blend_rl.promp.ProMP.fit` (``width``
            default: :func:`blend_rl.promp.default_width`).
        with_velocities: whether the returned skills score ``[q, qdot]`` states (the ProMPs are fitted on
            positions either way; their velocity rows follow from the basis derivatives).
        pads, styles: subsets (and order) to fit; default all pads and styles of ``demos``, in their order.

    Returns:
        :class:`StrokeSkills` with ``promps[pad]`` = one ProMP per style and the demos' ``pre_s``/``post_s``.
    """
    if not isinstance(demos, Demonstrations):
        demos = load_demonstrations(demos)
    demos = demos.select(pads, styles)
    window = demos.pre_s + demos.post_s
    promps: dict[str, list[ProMP]] = {}
    for pad in demos.pads:
        promps[pad] = []
        for style in demos.styles:
            q = demos.positions[pad][style]
            times = np.broadcast_to(demos.times, q.shape[:2]).copy()
            promps[pad].append(
                ProMP.fit(
                    q,
                    times=times,
                    n_basis=n_basis,
                    width=width,
                    ridge=ridge,
                    cov_reg=cov_reg,
                    sigma_y=sigma_y,
                    duration=window,
                )  # fmt: skip
            )
    return StrokeSkills(promps, pre_s=demos.pre_s, post_s=demos.post_s, with_velocities=with_velocities)


def fit_report(skills: StrokeSkills, demos: Demonstrations) -> dict[str, Any]:
    """Diagnostics per pad and style (ProMP ``i`` of a pad = the demos' ``i``-th style).

    ``mean_err_max`` / ``mean_err_rms``: ProMP mean vs. demo mean positions [rad]; ``log_density``: mean
    per-step :meth:`ProMP.log_prob` of the demos it was fitted on; ``other_pad_log_density``: the same for
    the demos of the other pads (should be far lower); ``marginal_min_eig``: smallest eigenvalue of the
    per-step marginal covariances (conditioning).
    """
    phase = torch.as_tensor(demos.phases(), dtype=torch.float64)
    out: dict[str, Any] = {}
    for pad, plist in skills.promps.items():
        out[pad] = {}
        for style, promp in zip(demos.styles, plist, strict=True):
            q = demos.positions[pad][style]
            mean = promp.mean_trajectory(phase).numpy()
            err = np.abs(mean - q.mean(0))
            lp = promp.log_prob(torch.as_tensor(q), phase).mean().item()
            others = [demos.positions[o][style] for o in demos.pads if o != pad]
            lp_other = (
                float(np.mean([promp.log_prob(torch.as_tensor(o), phase).mean().item() for o in others]))
                if others
                else None
            )
            cov = promp.cov_trajectory(phase)
            out[pad][style] = {
                "mean_err_max": float(err.max()),
                "mean_err_rms": float(np.sqrt(np.mean(err**2))),
                "log_density": lp,
                "other_pad_log_density": lp_other,
                "marginal_min_eig": float(torch.linalg.eigvalsh(cov).min()),
            }
    return out


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m blend_rl.drum.fit_skills", description="Fit per-pad stroke ProMPs from demonstrations."
    )
    parser.add_argument(
        "--demos", default="data/drum/demos.npz", help="demonstrations (.npz from blend_rl.drum.teacher)"
    )
    parser.add_argument("--out", default="data/drum/skills.pt", help="output StrokeSkills file (.pt)")
    parser.add_argument("--n-basis", type=int, default=DEFAULT_N_BASIS)
    parser.add_argument("--cov-reg", type=float, default=DEFAULT_COV_REG)
    parser.add_argument("--ridge", type=float, default=1e-12)
    parser.add_argument("--sigma-y", type=float, default=0.0, help="isotropic observation noise (default 0)")
    parser.add_argument("--with-velocities", action="store_true", help="skills score [q, qdot] states")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        demos = load_demonstrations(args.demos)
    except (FileNotFoundError, DemoDataError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    skills = fit_stroke_skills(
        demos, n_basis=args.n_basis, ridge=args.ridge, cov_reg=args.cov_reg, sigma_y=args.sigma_y,
        with_velocities=args.with_velocities,
    )  # fmt: skip
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    skills.save(out)
    report = fit_report(skills, demos)
    sidecar = out.with_suffix(".fit.json")  # not ".json": must not clobber the demos' sidecar of the same stem
    sidecar.write_text(
        json.dumps(
            {
                "demos": str(args.demos),
                "pads": list(skills.pads),
                "styles": list(demos.styles),  # ProMP i of every pad is style i
                "n_basis": args.n_basis,
                "cov_reg": args.cov_reg,
                "ridge": args.ridge,
                "sigma_y": args.sigma_y,
                "with_velocities": args.with_velocities,
                "pre_s": skills.pre_s,
                "post_s": skills.post_s,
                "report": report,
            },
            indent=2,
        )
        + "\n"
    )
    for pad, per in report.items():
        for style, r in per.items():
            other = r["other_pad_log_density"]
            print(
                f"  {pad:>10s} {style:<7s} mean err max {r['mean_err_max']:.4f} rms {r['mean_err_rms']:.4f} rad, "
                f"log-density {r['log_density']:.1f}/step (other pads {other if other is None else round(other, 1)})"
            )
    size = out.stat().st_size
    print(f"wrote {out} ({size / 1024:.0f} KiB, styles {list(demos.styles)}) and {sidecar} in "
          f"{time.perf_counter() - start:.1f} s")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
