"""The objective of one plan (Eqs. 6.1-6.3 and the feasibility terms, :class:`PlanProblem`), its initial
plan and its optimiser (:func:`optimise_plan`: L-BFGS or Adam).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import mujoco
import numpy as np
import torch

from blend_rl.drum.trajopt.fk import tip_position_torch
from blend_rl.drum.trajopt.setup import DrumSetup, TrajOptSettings
from blend_rl.envs.drumkit.score import Score
from blend_rl.envs.drumkit.skills import stroke_phase, stroke_phases_by_pad

# ------------------------------------------------------------------------------------------------ objective


class PlanProblem:
    """The objective (module docstring) for one score and one set of window shifts, on a plan of ``n + 1`` steps
    (``x_0`` = ready posture, fixed). ``x`` passed to :meth:`terms` is the free part ``(n, dof)`` (steps 1..n).
    """

    def __init__(self, setup: DrumSetup, score: Score, shifts: np.ndarray, settings: TrajOptSettings) -> None:
        self.setup = setup
        self.score = score
        self.settings = settings
        skills = setup.skills
        self.n = n = setup.n_steps(score)
        self.dt = setup.dt
        self.x0 = torch.as_tensor(setup.ready, dtype=torch.float64)
        self.onsets = np.array([nt.time_s for nt in score.notes], dtype=np.float64) + np.asarray(shifts, np.float64)
        self.note_pads = [nt.pad for nt in score.notes]
        times = np.arange(1, n + 1, dtype=np.float64) * self.dt - setup.count_in_s  # score time of steps 1..n
        self.times = times
        pre, post = skills.pre_s, skills.post_s
        groups: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        if settings.windows == "score":
            phase, active, idx = stroke_phase(times, self.onsets, pre, post)
            for pad in skills.pads:
                sel = active & np.array([self.note_pads[i] == pad if i >= 0 else False for i in idx], dtype=bool)
                groups[pad] = (np.nonzero(sel)[0], phase[sel], idx[sel])
        else:
            by_pad = stroke_phases_by_pad(times, self.onsets, self.note_pads, skills.pads, pre, post)
            for pad, (phase, active, idx) in by_pad.items():
                groups[pad] = (np.nonzero(active)[0], phase[active], idx[active])
        # Strike zones (|t - planned onset| <= strike_zone_s): contact is intended there, so the pad's clearance
        # does not apply, and the pad may supply any force along the tip's vertical (see the torque term).
        zone = np.abs(times[:, None] - self.onsets[None, :]) <= float(settings.strike_zone_s)  # (n, notes)
        self.in_zone = torch.as_tensor(zone.any(1) if zone.size else np.zeros(n, bool))[:-1]  # steps 1..n-1
        self.clear_mask = {}
        for pad in setup.pad_geometry:
            mine = np.array([p == pad for p in self.note_pads], dtype=bool)
            busy = zone[:, mine].any(1) if mine.any() else np.zeros(n, bool)
            self.clear_mask[pad] = torch.as_tensor(~busy)
        # Strike: the tip at each planned onset (linear interpolation between the neighbouring steps).
        pos = (self.onsets + setup.count_in_s) / self.dt  # fractional step index (full plan indexing)
        k0 = np.clip(np.floor(pos).astype(np.int64), 0, n - 1)
        self.strike_k0 = torch.as_tensor(k0)
        self.strike_w = torch.as_tensor(np.clip(pos - k0, 0.0, 1.0))
        self.strike_pad = [setup.pad_geometry[p] for p in self.note_pads]
        self.torque_max = torch.as_tensor(setup.force_limit * float(settings.torque_scale))
        self.inertia: torch.Tensor | None = None  # (n - 1, dof, dof) and (n - 1, dof): see linearise()
        self.bias: torch.Tensor | None = None
        self.entries: list[dict[str, Any]] = []
        self.vel = skills.with_velocities
        for pad, (steps, phases, notes) in groups.items():
            if steps.size == 0:
                continue
            z = torch.as_tensor(phases, dtype=torch.float64)
            means, inv, const = [], [], []
            for p in skills.promps[pad]:
                p64 = p.to(dtype=torch.float64, device="cpu")
                mean, cov = p64.marginal(z, with_velocities=self.vel)
                chol = torch.linalg.cholesky(cov)
                eye = torch.eye(cov.shape[-1], dtype=torch.float64).expand_as(cov)
                inv.append(torch.linalg.solve_triangular(chol, eye, upper=False))
                log_det = chol.diagonal(dim1=-2, dim2=-1).log().sum(-1)
                const.append(-0.5 * cov.shape[-1] * math.log(2 * math.pi) - log_det)
                means.append(mean)
            self.entries.append({"pad": pad, "steps": torch.as_tensor(steps), "note": notes, "phase": phases,
                                 "mean": torch.stack(means, 1), "inv": torch.stack(inv, 1),
                                 "const": torch.stack(const, 1)})  # fmt: skip

    def full(self, x: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.x0[None], x], 0)

    def linearise(self, x: np.ndarray) -> None:
        """Joint-space inertia ``M(x_k)`` and bias forces ``c(x_k, v_k)`` (gravity, Coriolis) along the free plan
        ``x`` (n, dof), for the torque term ``tau_k = M_k a_k + c_k`` (MuJoCo, contacts off)."""
        full = np.concatenate([self.setup.ready[None], np.asarray(x, dtype=np.float64)], 0)
        m, d, dof = self.setup.model, self.setup._data, self.setup.dof
        inertia = np.zeros((self.n - 1, dof, dof))
        bias = np.zeros((self.n - 1, dof))
        vertical = np.zeros((self.n - 1, dof))
        mat = np.zeros((m.nv, m.nv))
        jac = np.zeros((3, m.nv))
        site = self.setup.tip_site
        saved = m.opt.disableflags
        m.opt.disableflags = saved | int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        try:
            for k in range(1, self.n):
                d.qpos[:dof] = full[k]
                d.qvel[:dof] = (full[k + 1] - full[k - 1]) / (2 * self.dt)
                mujoco.mj_forward(m, d)
                mujoco.mj_fullM(m, d, mat)
                inertia[k - 1] = mat[:dof, :dof]
                bias[k - 1] = d.qfrc_bias[:dof]
                mujoco.mj_jacSite(m, d, jac, None, site)
                vertical[k - 1] = jac[2, :dof]
        finally:
            m.opt.disableflags = saved
        self.inertia = torch.as_tensor(inertia)
        self.bias = torch.as_tensor(bias)
        # Unit generalised-force direction of a vertical force on the tip (J_z^T normalised): in strike zones the
        # pad may supply torque along it, so only the remainder counts against the motors' limits.
        norm = np.linalg.norm(vertical, axis=1, keepdims=True)
        self.vertical = torch.as_tensor(np.where(norm > 1e-9, vertical / np.maximum(norm, 1e-9), 0.0))

    def terms(self, x: torch.Tensor) -> dict[str, torch.Tensor]:
        """The objective's terms, summed over the plan (all rewards: penalties are <= 0): ``promp`` (Eq. 6.1),
        ``vaj`` (Eq. 6.2), ``torque``, ``clearance``, ``strike``; the objective is their sum."""
        full = self.full(x)
        promp = x.new_zeros(())
        if self.vel:
            vel = torch.diff(full, dim=0) / self.dt  # velocity of steps 1..n (backward difference)
            states = torch.cat([x, vel], -1)
        else:
            states = x
        for e in self.entries:
            y = states[e["steps"]]  # (E, D)
            white = torch.einsum("epij,epj->epi", e["inv"], y[:, None, :] - e["mean"])
            lp = e["const"] - 0.5 * (white * white).sum(-1)  # (E, P)
            promp = promp + torch.logsumexp(lp, dim=1).sum()
        ext = torch.cat([self.x0[None], self.x0[None], full], 0)
        v = torch.diff(ext, dim=0) / self.dt
        a = torch.diff(v, dim=0) / self.dt
        j = torch.diff(a, dim=0) / self.dt
        vaj = -((v[2:] ** 2).sum() + (a[1:] ** 2).sum() + (j**2).sum()) / float(self.settings.vaj_alpha)
        st = self.settings
        out = {"promp": promp, "vaj": vaj}
        # Feasibility terms (not in Eq. 6.3; weight 0 switches each off):
        if st.torque_weight > 0 and self.n > 1:
            if self.inertia is None:
                self.linearise(x.detach().numpy())
            acc = (full[2:] - 2 * full[1:-1] + full[:-2]) / self.dt**2  # central, steps 1..n-1
            tau = torch.einsum("kij,kj->ki", self.inertia, acc) + self.bias
            along = (tau * self.vertical).sum(-1, keepdim=True) * self.vertical
            tau = torch.where(self.in_zone[:, None], tau - along, tau)
            over = torch.relu(tau.abs() - self.torque_max)
            out["torque"] = -float(st.torque_weight) * (over**2).sum()
        else:
            out["torque"] = x.new_zeros(())
        if st.clearance_weight > 0 or st.strike_weight > 0:
            dof, length = self.setup.dof, self.setup.kit.stick_length
            tip = tip_position_torch(full, dof, length)  # (n + 1, 3)
            clear = x.new_zeros(())
            for pad, (cx, cy, cz, reach) in self.setup.pad_geometry.items():
                dxy = torch.sqrt((tip[1:, 0] - cx) ** 2 + (tip[1:, 1] - cy) ** 2 + 1e-12)
                near = torch.sigmoid((reach + 0.01 - dxy) / 0.005)  # ~1 over the pad (+1 cm), ~0 beyond
                height_mm = (tip[1:, 2] - cz) * 1e3
                gap = torch.relu(float(st.clearance_mm) - height_mm) * near
                clear = clear + (gap[self.clear_mask[pad]] ** 2).sum()
            out["clearance"] = -float(st.clearance_weight) * clear
            strike = x.new_zeros(())
            if len(self.strike_pad):
                z = tip[self.strike_k0, 2] * (1 - self.strike_w) + tip[self.strike_k0 + 1, 2] * self.strike_w
                cz = torch.as_tensor([g[2] for g in self.strike_pad], dtype=z.dtype)
                strike = (torch.relu((z - cz) * 1e3 + float(st.strike_depth_mm)) ** 2).sum()
            out["strike"] = -float(st.strike_weight) * strike
        else:
            out["clearance"] = x.new_zeros(())
            out["strike"] = x.new_zeros(())
        return out


def initial_plan(problem: PlanProblem, styles: Sequence[int], init: str = "promp") -> np.ndarray:
    """Free plan (n, dof) to start from: ready posture, or the chosen ProMP's mean inside each note's window
    (the note with the nearest onset where windows overlap) joined by linear interpolation (then held)."""
    n, dof = problem.n, problem.setup.dof
    x0 = problem.setup.ready
    if init == "ready":
        return np.tile(x0, (n, 1))
    known = np.full((n + 1, dof), np.nan)
    known[0] = x0
    dist = np.full(n + 1, np.inf)
    skills = problem.setup.skills
    for e in problem.entries:
        steps = e["steps"].numpy()
        for s, note, ph in zip(steps, e["note"], e["phase"], strict=False):
            d = abs(problem.times[s] - problem.onsets[note])
            if d < dist[s + 1]:
                dist[s + 1] = d
                promp = skills.promps[e["pad"]][int(styles[note])]
                known[s + 1] = promp.mean_trajectory(torch.tensor(float(ph), dtype=promp.dtype)).numpy()
    have = np.nonzero(~np.isnan(known[:, 0]))[0]
    out = known.copy()
    # Gaps between windows: a quintic smoothstep (zero velocity and acceleration at both ends) from the last
    # known posture to the next; after the last window the posture is held.
    for a, b in zip(have[:-1], have[1:], strict=False):
        if b - a > 1:
            tau = (np.arange(a + 1, b) - a) / (b - a)
            s = tau**3 * (10 - 15 * tau + 6 * tau**2)
            out[a + 1 : b] = known[a] + s[:, None] * (known[b] - known[a])
    out[have[-1] + 1 :] = known[have[-1]]
    return out[1:]


def optimise_plan(
    problem: PlanProblem,
    x_init: np.ndarray,
    iterations: int,
    settings: TrajOptSettings,
    on_iteration: Callable[[int, dict[str, float]], None] | None = None,
) -> tuple[np.ndarray, list[dict[str, float]]]:
    """Maximise Eq. 6.3 from ``x_init`` for ``iterations`` optimiser steps; returns (plan, per-step terms)."""
    x = torch.tensor(np.asarray(x_init, dtype=np.float64), requires_grad=True)

    def make_optimizer():
        if settings.optimizer == "lbfgs":
            return torch.optim.LBFGS([x], lr=float(settings.lr), max_iter=1, max_eval=25,
                                     history_size=int(settings.history_size), line_search_fn="strong_wolfe",
                                     tolerance_grad=1e-12, tolerance_change=1e-15)  # fmt: skip
        return torch.optim.Adam([x], lr=float(settings.lr))

    opt = make_optimizer()
    uses_dynamics = settings.torque_weight > 0
    if uses_dynamics:
        problem.linearise(x.detach().numpy())

    def closure():
        opt.zero_grad()
        t = problem.terms(x)
        loss = -sum(t.values())
        loss.backward()
        return loss

    history: list[dict[str, float]] = []
    prev = math.inf
    stall = 0
    for it in range(int(iterations)):
        opt.step(closure)
        with torch.no_grad():
            t = problem.terms(x)
        rec = {k: float(v) for k, v in t.items()}
        rec["objective"] = sum(rec.values())
        rec["loss"] = -rec["objective"]
        history.append(rec)
        if on_iteration is not None:
            on_iteration(it, rec)
        if not math.isfinite(rec["loss"]):
            raise FloatingPointError("trajectory optimisation diverged (non-finite objective); lower algo.lr")
        # L-BFGS stops making progress long before the budget on easy plans: stop when it has stalled.
        stall = stall + 1 if abs(prev - rec["loss"]) <= 1e-10 * max(1.0, abs(rec["loss"])) else 0
        prev = rec["loss"]
        if uses_dynamics and (it + 1) % int(settings.linearise_every) == 0 and it + 1 < int(iterations):
            # The torque term is linear in the accelerations around the plan it was linearised at: refresh it
            # (a new objective, so L-BFGS's curvature history starts over).
            problem.linearise(x.detach().numpy())
            opt = make_optimizer()
            stall = 0
            prev = math.inf
            continue
        if settings.optimizer == "lbfgs" and stall >= 3:
            break
    return x.detach().numpy().copy(), history
