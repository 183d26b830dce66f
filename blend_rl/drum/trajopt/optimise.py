"""The whole loop for a score: calibrate the strokes, choose their styles, optimise, play and re-time
(:func:`optimise_score`), with the rate and stroke-scaling helpers.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from blend_rl.drum.metrics import DEFAULT_WINDOW_S, evaluate_performance
from blend_rl.drum.playback import Performance, play_targets
from blend_rl.drum.trajopt.objective import PlanProblem, initial_plan, optimise_plan
from blend_rl.drum.trajopt.servo import servo_targets
from blend_rl.drum.trajopt.setup import STYLE_SCALE_UP, VELOCITY_MS, DrumSetup, TrajOptSettings
from blend_rl.envs.drumkit.hits import Hit, velocity_to_speed
from blend_rl.envs.drumkit.score import Note, Score


def _note_hits(score: Score, hits: Sequence[Hit], window: float) -> list[Hit | None]:
    """Per note: the nearest unclaimed hit on its pad within ``window`` (nearest pairs first), or None."""
    out: list[Hit | None] = [None] * len(score.notes)
    pairs = sorted(
        (abs(h.time_s - nt.time_s), i, j)
        for i, nt in enumerate(score.notes)
        for j, h in enumerate(hits)
        if h.pad == nt.pad and abs(h.time_s - nt.time_s) <= window
    )
    used: set[int] = set()
    for _, i, j in pairs:
        if out[i] is None and j not in used:
            out[i] = hits[j]
            used.add(j)
    return out


# ------------------------------------------------------------------------------------------------ calibration


def calibrate_strokes(setup: DrumSetup, settings: TrajOptSettings) -> dict[str, list[dict[str, Any]]]:
    """Plan and play every (pad, ProMP) once, alone: ``{pad: [{"delay_ms", "velocity"}, ...]}``.

    ``delay_ms`` is the contact time minus the planned onset (None if the stroke missed), ``velocity`` the hit
    velocity and ``speed`` the impact speed [m/s] (None if missed).
    """
    out: dict[str, list[dict[str, Any]]] = {}
    probe = dict(settings.__dict__)
    probe["init"] = "promp"
    probe_settings = TrajOptSettings(**probe)
    for pad in setup.playable_pads:
        out[pad] = []
        for i in range(len(setup.skills.promps[pad])):
            score = Score((Note(0.0, pad, 64),), name=f"calibration_{pad}_{i}")
            problem = PlanProblem(setup, score, np.zeros(1), probe_settings)
            x, _ = optimise_plan(problem, initial_plan(problem, [i]), settings.calibration_iterations, probe_settings)
            plan = problem.full(torch.as_tensor(x)).numpy()
            targets = servo_targets(setup, plan, settings.feedforward, problem.onsets, settings.strike_zone_s)
            perf = play_targets(setup, score, targets)
            hit = _note_hits(score, perf.hits, settings.timing_window_s)[0]
            out[pad].append({"style": setup.style_names[pad][i], "delay_ms": None if hit is None else hit.time_s * 1e3,
                             "velocity": None if hit is None else int(hit.velocity),
                             "speed": None if hit is None else float(hit.speed)})  # fmt: skip
    return out


def choose_styles(
    score: Score,
    setup: DrumSetup,
    calibration: Mapping[str, Sequence[Mapping[str, Any]]] | None,
    scale_up_to: float | None = None,
):
    """Per note, the index of the ProMP whose calibrated hit velocity is nearest the note's velocity.

    ``scale_up_to`` (for ``follow_velocity``, whose gains then scale each stroke to its note): the loudest ProMP
    whose calibrated velocity does not exceed the note's if at most this gain on its impact speed reaches the
    note's, else the nearest. Scaling up is preferred because a stroke scaled *down* lifts less on its way
    between the pads and can brush the other one (measured: an extra tom hit); but not too far up, because the
    rate bound caps a big gain in fast passages (measured: alternating triplets at MIDI 88 came out at ~40 from a
    medium stroke scaled 1.9x, at ~57 from the loud one).
    Without calibration, the pad's ProMPs are assumed ordered soft to loud and split the velocity range evenly.
    """
    styles = []
    speed_range = tuple(setup.env.config.speed_range)
    for nt in score.notes:
        n_styles = len(setup.skills.promps[nt.pad])
        cal = calibration.get(nt.pad) if calibration else None
        if cal and any(c["velocity"] is not None for c in cal):
            cands = [(abs(c["velocity"] - nt.velocity), i) for i, c in enumerate(cal) if c["velocity"] is not None]
            choice = min(cands)[1]
            if scale_up_to is not None:
                wanted = velocity_to_speed(nt.velocity, speed_range)
                below = [(-c["speed"], i) for i, c in enumerate(cal) if c.get("speed") and c["speed"] <= wanted
                         and wanted <= scale_up_to * c["speed"]]  # fmt: skip
                choice = min(below)[1] if below else choice
            styles.append(choice)
        else:
            styles.append(min(n_styles - 1, int((nt.velocity - 1) * n_styles / 127)))
    return styles


# ------------------------------------------------------------------------------------------------ the whole loop


@dataclass
class TrajOptResult:
    """Output of :func:`optimise_score`."""

    score: Score
    plan: np.ndarray  # (n + 1, dof) optimised joint trajectory (step 0 = ready posture)
    targets: np.ndarray  # (n, dof) joint targets played
    shifts: np.ndarray  # (notes,) window shift per note [s]
    styles: list[int]  # ProMP chosen to initialise each note
    performance: Performance
    evaluation: dict[str, Any]  # evaluate_performance of the kept round
    rounds: list[dict[str, Any]] = field(default_factory=list)  # per timing round: figures
    calibration: dict[str, Any] | None = None
    history: list[dict[str, float]] = field(default_factory=list)  # every optimiser step, all rounds
    gains: list[float] | None = None  # per note: the stroke gain of the kept round (follow_velocity), else None
    elapsed_s: float = 0.0


def optimise_score(
    setup: DrumSetup,
    score: Score,
    settings: TrajOptSettings,
    *,
    logger: Any = None,
    progress: Callable[[str], None] | None = None,
    calibration: dict[str, Any] | None = None,
) -> TrajOptResult:
    """Optimise, play and re-time a trajectory for ``score`` (see the module docstring); logs to ``logger``
    (``train/loss``, ``train/promp``, ``train/vaj`` per optimiser step; ``train/timing/*`` per round)."""
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    if calibration is None and settings.calibrate:
        calibration = calibrate_strokes(setup, settings)
        say(
            "stroke calibration: "
            + ", ".join(
                f"{pad}/{c['style']}: delay {c['delay_ms'] if c['delay_ms'] is None else round(c['delay_ms'], 1)} ms, "
                f"velocity {c['velocity']}"
                for pad, lst in calibration.items()
                for c in lst
            )
        )
    styles = choose_styles(score, setup, calibration, STYLE_SCALE_UP if settings.follow_velocity else None)
    shifts = np.zeros(len(score.notes))
    if calibration:
        for i, (nt, s) in enumerate(zip(score.notes, styles, strict=False)):
            delay = calibration[nt.pad][s]["delay_ms"]
            shifts[i] = -delay / 1e3 if delay is not None else 0.0

    history: list[dict[str, float]] = []
    step_counter = [0]

    def on_iteration(_: int, rec: dict[str, float]) -> None:
        history.append(rec)
        k = step_counter[0]
        step_counter[0] += 1
        if logger is not None and k % int(settings.log_every) == 0:
            logger.scalars({f"train/{name}": value for name, value in rec.items()}, k)

    problem = PlanProblem(setup, score, shifts, settings)
    x, _ = optimise_plan(problem, initial_plan(problem, styles, settings.init), settings.iterations, settings,
                         on_iteration)  # fmt: skip
    optimised = problem.full(torch.as_tensor(x)).numpy()
    deltas = np.zeros(len(score.notes))
    follow = bool(settings.follow_velocity)
    speed_range = tuple(setup.env.config.speed_range)
    wanted = np.array([velocity_to_speed(nt.velocity, speed_range) for nt in score.notes])  # impact speeds [m/s]
    g_lo, g_hi = (float(v) for v in settings.velocity_gain_range)
    gains = np.ones(len(score.notes))
    if follow and calibration:
        for i, (nt, s) in enumerate(zip(score.notes, styles, strict=True)):
            natural = calibration[nt.pad][s].get("speed")
            if natural:  # the style's own impact speed: scale it to the note's
                gains[i] = np.clip(wanted[i] / natural, g_lo, g_hi)
    best_gain, best_off = gains.copy(), np.full(len(score.notes), np.inf)  # per note: its best gain so far
    rounds: list[dict[str, Any]] = []
    best: tuple[Any, ...] | None = None

    def build(g: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """This round's plan (strokes scaled by ``g`` unless None, re-timed) and its servo targets."""
        scaled = optimised if g is None else scale_strokes(optimised, setup, problem.onsets, g)
        plan = retime_plan(scaled, setup, score, deltas)
        return plan, servo_targets(setup, plan, settings.feedforward, planned, settings.strike_zone_s)

    for r in range(int(settings.timing_iterations) + 1):
        planned = np.array([nt.time_s for nt in score.notes]) + shifts - deltas
        if follow:  # no louder stroke than the rate bound lets the arm play (see _rate_limited_gains)
            gains = _rate_limited_gains(setup, planned, gains, build(None)[1], lambda g: build(g)[1])
        plan, targets = build(gains if follow else None)
        perf = play_targets(setup, score, targets)
        ev = evaluate_performance(score, perf.hits, window_s=DEFAULT_WINDOW_S, pads=setup.pads)
        found = _note_hits(score, perf.hits, settings.timing_window_s)
        errors = [None if h is None else h.time_s - nt.time_s for nt, h in zip(score.notes, found, strict=True)]
        timed = [e for e in errors if e is not None]
        vel_off = [abs(h.velocity - nt.velocity) for nt, h in zip(score.notes, found, strict=True) if h is not None]
        info = {"round": r, "f1": ev["f1"], "tp": ev["tp"], "timing_mean_abs_ms": ev["timing_mean_abs_ms"],
                "timing_max_abs_ms": ev["timing_max_abs_ms"], "missed": ev["missed"], "extra": ev["extra"],
                "wrong_pad": ev["wrong_pad"], "velocity_error": ev["velocity_error"],
                "retime_ms": [round(float(v) * 1e3, 3) for v in deltas]}  # fmt: skip
        if follow:
            info["gains"] = [round(float(g), 4) for g in gains]
        rounds.append(info)
        mean_abs = ev["timing_mean_abs_ms"]
        shown = "n/a" if mean_abs is None else f"{mean_abs:.2f} ms"
        vel = ev["velocity_error"]
        say(
            f"timing round {r}: F1 {ev['f1']:.3f}, mean |error| {shown}, velocity error "
            f"{'n/a' if vel is None else f'{vel:.1f}'}"
        )
        if logger is not None:
            logger.scalar("train/timing/f1", ev["f1"], r)
            if mean_abs is not None:
                logger.scalar("train/timing/mean_abs_ms", mean_abs, r)
                logger.scalar("train/timing/max_abs_ms", ev["timing_max_abs_ms"], r)
            if vel is not None:
                logger.scalar("train/timing/velocity_error", vel, r)
        cost = math.inf if mean_abs is None else mean_abs + (VELOCITY_MS * vel if follow and vel is not None else 0.0)
        key = (ev["tp"] - ev["extra"] - ev["wrong_pad"], -cost)
        if best is None or key > best[0]:
            best = (key, plan, targets, shifts - deltas, perf, ev, gains.copy())
        done = len(timed) == len(errors) and max(abs(e) for e in timed) * 1e3 <= settings.timing_tol_ms
        if follow:
            done = done and max(vel_off) <= settings.velocity_tol
        if done or r == int(settings.timing_iterations):
            break
        for i, (e, h) in enumerate(zip(errors, found, strict=True)):
            if e is not None:
                deltas[i] += e  # late by e -> play this note's part of the plan e earlier
            if not follow:
                continue
            if h is None:  # this gain lost the note: back to the best gain it had (1 if it never hit)
                gains[i] = best_gain[i] if np.isfinite(best_off[i]) else 1.0
                continue
            off = abs(h.velocity - score.notes[i].velocity)
            if off < best_off[i]:
                best_gain[i], best_off[i] = gains[i], off
            if h.speed > 0:
                # Impact speed is about proportional to the gain (until it saturates): one multiplicative step,
                # at most a factor 2 per round so that a saturated stroke does not throw the gain to the limit.
                gains[i] = np.clip(gains[i] * np.clip(wanted[i] / h.speed, 0.5, 2.0), g_lo, g_hi)
    assert best is not None
    _, plan, targets, kept_shifts, perf, ev, kept_gains = best
    return TrajOptResult(score=score, plan=plan, targets=targets, shifts=kept_shifts, styles=list(styles),
                         performance=perf, evaluation=ev, rounds=rounds, calibration=calibration, history=history,
                         gains=[float(g) for g in kept_gains] if follow else None,
                         elapsed_s=time.perf_counter() - t_start)  # fmt: skip


def rate_bounded(setup: DrumSetup, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """What the env plays of ``targets`` (n, dof) from the ready posture: ``(played, clipped)``, the targets after
    its rate bound (at most ``env.max_delta`` per step, within the joint limits) and, per step, whether the bound
    cut the move there."""
    prev, bound = setup.ready.copy(), setup.env.max_delta
    played = np.empty_like(np.asarray(targets, dtype=np.float64))
    clipped = np.zeros(len(targets), dtype=bool)
    for k, goal in enumerate(targets):
        step = goal - prev
        clipped[k] = bool(np.any(np.abs(step) > bound + 1e-9))
        prev = np.clip(prev + np.clip(step, -bound, bound), setup.q_lo, setup.q_hi)
        played[k] = prev
    return played, clipped


def _rate_limited_gains(
    setup: DrumSetup,
    planned: np.ndarray,
    gains: np.ndarray,
    unscaled: np.ndarray,
    targets_of: Callable[[np.ndarray], np.ndarray],
    tries: int = 8,
) -> np.ndarray:
    """``gains`` with every louder-than-planned stroke (gain > 1) toned down until it does not make the servos'
    targets outrun the rate bound (``env.max_delta`` per step) more often than the unscaled plan does between the
    previous onset and its own. A clipped target leaves the stick late and slow: the stroke then misses its
    onset (measured: the accents score lost 6 of 24 notes) instead of playing loud."""
    gains = np.asarray(gains, dtype=np.float64).copy()
    steps = np.rint((np.asarray(planned) + setup.count_in_s) / setup.dt).astype(np.int64)
    starts = np.concatenate([[0], steps[:-1]])
    base = np.cumsum(np.concatenate([[0], rate_bounded(setup, unscaled)[1]]))
    targets = targets_of(gains)
    for _ in range(tries):
        now = np.cumsum(np.concatenate([[0], rate_bounded(setup, targets)[1]]))
        n = len(now) - 1
        lo, hi = np.clip(starts, 0, n), np.clip(steps + 1, 0, n)
        over = (gains > 1.0) & ((now[hi] - now[lo]) > (base[hi] - base[lo]))
        if not over.any():
            break
        gains[over] = 1.0 + 0.7 * (gains[over] - 1.0)
        targets = targets_of(gains)
    return gains


def scale_strokes(plan: np.ndarray, setup: DrumSetup, onsets: Sequence[float], gains: Sequence[float]) -> np.ndarray:
    """The full plan with note ``n``'s stroke scaled by ``gains[n]`` (louder above 1, softer below).

    ``b(t)`` is a monotone cubic (PCHIP) through the plan's postures at the planned ``onsets`` (score time; the
    contact postures) and its first and last posture; the excursion ``x - b`` (the lift and downstroke) is scaled
    by ``g(t)``, which holds ``gains[n]`` over note ``n``'s downstroke (the ProMP window before its onset, at most
    half the gap to the previous note) and moves monotonically between notes through at least 1 half-way (no
    stroke is shrunk while the arm travels between pads; 1 before the first note and after the last). The
    postures at the onsets are unchanged, so the stick still meets the pad where and when planned, at a speed
    about ``gains[n]`` times the plan's. Clipped to the joint limits.
    """
    from scipy.interpolate import PchipInterpolator

    plan = np.asarray(plan, dtype=np.float64)
    gains = np.asarray(gains, dtype=np.float64)
    if gains.size == 0 or np.all(gains == 1.0):
        return plan.copy()
    n = plan.shape[0]
    t = np.arange(n) * setup.dt - setup.count_in_s
    k = np.clip(np.rint((np.asarray(onsets, dtype=np.float64) + setup.count_in_s) / setup.dt).astype(np.int64),
                1, n - 2)  # fmt: skip
    k = np.maximum.accumulate(k)
    keep = np.concatenate([[True], np.diff(k) > 0])  # two notes on one step (cannot happen above min_gap_s)
    base = PchipInterpolator(np.concatenate([[t[0]], t[k[keep]], [t[-1]]]),
                             np.concatenate([plan[:1], plan[k[keep]], plan[-1:]]), axis=0)(t)  # fmt: skip
    knots, values, prev, prev_gain = [t[0]], [1.0], t[0], 1.0
    for kn, g in zip(k[keep], gains[keep], strict=True):
        hold = min(float(setup.skills.pre_s), 0.5 * (t[kn] - prev))
        # Half-way through the move from the previous note, no softer than planned: b runs from one pad's
        # contact posture to the next one's, and a shrunk excursion there skims the pad in between (measured:
        # an extra tom hit on the way from a soft snare stroke to a soft tom stroke).
        knots += [0.5 * (prev + t[kn] - hold), t[kn] - hold, t[kn]]
        values += [max(1.0, prev_gain, g), g, g]
        prev, prev_gain = t[kn], g
    knots.append(t[-1] + setup.dt)
    values.append(1.0)
    knots_a, values_a = np.asarray(knots), np.asarray(values)
    ok = np.concatenate([[True], np.diff(knots_a) > 0])  # drop a zero-length hold (a note right after the start)
    gain = PchipInterpolator(knots_a[ok], values_a[ok])(t)
    out = base + gain[:, None] * (plan - base)
    out[0] = plan[0]
    return np.clip(out, setup.q_lo, setup.q_hi)


def retime_plan(plan: np.ndarray, setup: DrumSetup, score: Score, deltas: np.ndarray) -> np.ndarray:
    """The full plan played ``deltas[n]`` seconds earlier around note ``n`` (a smooth time warp).

    ``x'(t) = x(t + delta(t))`` with ``delta`` interpolated between the notes' onsets by a monotone cubic
    (PCHIP; constant before the first and after the last note), and ``x`` resampled by PCHIP too, so no
    stroke overshoots; ``x'(0)`` stays the ready posture.
    """
    from scipy.interpolate import PchipInterpolator

    deltas = np.asarray(deltas, dtype=np.float64)
    if not np.any(deltas):
        return np.array(plan, dtype=np.float64, copy=True)
    n = plan.shape[0]
    t = np.arange(n) * setup.dt
    knots = np.array([nt.time_s for nt in score.notes]) + setup.count_in_s
    if len(knots) == 1:
        delta = np.full(n, deltas[0])
    else:
        delta = PchipInterpolator(knots, deltas, extrapolate=False)(t)
        delta = np.where(t < knots[0], deltas[0], np.where(t > knots[-1], deltas[-1], delta))
    tau = np.clip(t + delta, 0.0, t[-1])
    out = PchipInterpolator(t, plan, axis=0)(tau)
    out[0] = plan[0]
    return out
