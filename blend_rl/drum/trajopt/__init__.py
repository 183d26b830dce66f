"""Trajectory optimisation for a whole drum score on the ProMP reward (thesis Chapter 6, Eqs. 6.1-6.3).

What is optimised
-----------------
The *planned joint trajectory* ``x_k`` (``k = 0 .. n`` at the env's control rate, over count-in + score + tail;
``x_0`` is the ready posture, fixed) maximises, with torch autograd and L-BFGS (strong-Wolfe line search;
``optimizer="adam"`` is the alternative), initialised from the ProMP mean of the stroke chosen for each note
(``init="promp"``; smooth quintic blends between windows) or from the ready posture (``init="ready"``),

    J(x) = sum_k r_promp(x_k, k) + sum_k r_vaj(x, k)                   (Eq. 6.3, the thesis's objective)
           + torque + clearance + strike                               (feasibility terms, below)

* ``r_promp`` (Eq. 6.1): ``sum_j log sum_i exp(log p_j(i)(x_k | z_j(k)))`` over the pads ``j`` whose stroke
  window is active at step ``k`` (``i`` runs over the pad's ProMPs: soft / medium / loud). The ProMPs describe
  the *measured* joint positions of demonstrated strokes, so ``x`` is the motion the arm should make.
* ``r_vaj`` (Eq. 6.2): ``-(|v_k|^2 + |a_k|^2 + |j_k|^2) / vaj_alpha`` with backward differences of ``x`` at the
  control rate (zero velocity and acceleration before step 1, as in :class:`DrumKitEnv`).

The ProMPs know nothing about the motors or the geometry between strokes, and Eq. 6.3 alone gives plans the
arm cannot follow (a 0.57 rad shoulder swing between pads in 0.1 s needs ~3x J1's torque) or that skim a pad on
the way to the next one. Three penalties (each off with weight 0) keep the plan playable:

* ``torque``: ``-torque_weight * sum relu(|tau_k| - torque_scale * tau_max)^2`` [Nm^2] with
  ``tau_k = M(x_k) a_k + c(x_k, v_k)`` (MuJoCo's inertia and gravity/Coriolis forces along the plan, refreshed
  every ``linearise_every`` steps; central-difference accelerations). In a *strike zone* (``+-strike_zone_s``
  around a planned onset) the pad may supply any force along the tip's vertical, so the component of ``tau``
  along ``J_z^T`` is not charged there.
* ``clearance``: ``-clearance_weight * sum relu(clearance_mm - h)^2`` [mm^2] for the tip-centre height ``h``
  above the contact height of every pad the tip is over (smooth horizontal mask), except the pad's own strike
  zones.
* ``strike``: ``-strike_weight * sum_n relu(h_n + strike_depth_mm)^2`` with ``h_n`` the planned tip height
  over the note's pad at its planned onset: the plan aims ``strike_depth_mm`` *below* the surface (as the
  demonstrations' teacher did), so the stick meets the pad moving, at a well-defined time, instead of grazing it.

Windows
-------
Note ``n`` has the stroke window ``[onset_n + shift_n - pre_s, onset_n + shift_n + post_s]`` (``shift_n``: timing
compensation). ``windows="pad"`` applies the rule of :func:`~blend_rl.envs.drumkit.skills.stroke_phase` per pad --
Eq. 6.1 literally: where two pads' windows overlap (notes on different pads closer than ``pre_s + post_s``) both
densities are summed, which pulls the arm between the drums. ``windows="score"`` (default) applies the same rule
to the whole score: at each step only the nearest upcoming-or-current note (of any pad) scores the arm, so a
stroke keeps the arm until its follow-through ends and the next note's window takes over part-way through its
upswing. The two rules agree whenever consecutive notes are at least ``pre_s + post_s`` apart.

Joint targets (what the position servos get)
--------------------------------------------
Targets are held for a control interval (as in :class:`DrumKitEnv`), so each is computed at the interval's
middle, ``x_m = (x_k + x_k+1) / 2``, ``v_m = (x_k+1 - x_k) / dt``, ``a_m`` (central differences of ``v``):
``u_k = x_m + (tau + kv v_m) / kp`` with the servo gains ``kp, kv``, so that the servo force
``kp (u - q) - kv qdot`` equals ``tau`` when the arm is on the plan. ``feedforward="inverse_dynamics"``
(default): ``tau`` = MuJoCo inverse dynamics of ``(x_m, v_m, a_m)`` without contacts, clipped to the torque
limits, with ``a_m = 0`` in strike zones (the pad, not the motors, reverses the stick). ``"servo"``: gravity and
Coriolis only (the law the demonstrations were recorded with). ``"none"``: ``u_k = x_m`` (the arm then lags and
sags so much that most strokes miss). Targets are clipped to the joint limits.

Playing, calibration and re-timing
----------------------------------
The targets are played in :class:`~blend_rl.envs.drumkit.env.DrumKitEnv` (no initial noise, ``max_delta`` large
enough that no action is clipped); hits come from its hit detector, in score time. The stick still meets the
pad a few ms off the planned onset, so:

1. *Stroke calibration* (``calibrate=true``): every (pad, ProMP) is planned and played alone, once; its contact
   delay and hit velocity are recorded. Each note gets the ProMP whose calibrated hit velocity is nearest its
   velocity (that ProMP's mean initialises the note), and ``shift_n = -delay``. Without calibration the pad's
   ProMPs are taken as ordered soft to loud and split the velocity range evenly.
2. The whole score is optimised once.
3. *Re-timing rounds* (at most ``timing_iterations``): play, match each note with the nearest hit on its pad
   within ``timing_window_s``, and play that note's part of the plan earlier by the error: the plan is resampled
   at ``t + delta(t)`` (:func:`retime_plan`, a smooth monotone time warp through the notes' ``delta_n``). It stops
   once every note is hit within ``timing_tol_ms``; the best round (most matched notes net of extra and wrong-pad
   hits, then lowest mean |error|) is kept. A time warp of a fixed plan moves its contact times almost exactly by
   the warp, which re-optimising with shifted windows does not (the optimum moves in other ways too).
4. *Dynamics* (``follow_velocity=true``, in the same rounds): the ProMPs know three stroke styles, the score
   asks for any velocity. Each note's stroke is scaled by a gain ``g_n`` (:func:`scale_strokes`: the plan's
   excursion from a smooth path through the contact postures, ``x' = b + g (x - b)``, held at ``g_n`` over the
   note's downstroke), which scales its impact speed almost in proportion (measured on single strokes: ``g``
   0.5 / 1 / 1.5 hit at 0.5 / 1 / 1.4-1.55x the style's speed, until the torque limits and the rate bound
   saturate it). The note's style is the loudest at or below its velocity that a gain of at most
   ``STYLE_SCALE_UP`` brings there (else the nearest, see :func:`choose_styles`); ``g_n`` starts at the target
   speed (:func:`~blend_rl.envs.drumkit.hits.velocity_to_speed` of the note's velocity) over the style's
   calibrated speed, and every round multiplies it by target over measured speed (clipped to
   ``velocity_gain_range``; a note the gain lost goes back to its best gain). Before each play, gains above 1
   are toned down wherever they make the targets outrun the rate bound (``env.max_delta``) more often than the
   unscaled plan does: loud notes in fast passages stay as loud as the arm can play them on time. Re-timing
   stops once every note is also within ``velocity_tol`` MIDI units; the best round is chosen on timing plus
   ``VELOCITY_MS`` ms per MIDI unit of mean velocity error.

Nothing here depends on a particular score: the same loop runs for any score the kit can play.

Files
-----
:func:`save_trajectory` writes ``trajectory.npz`` (arrays ``targets`` ``(n, dof)`` -- what is played --, ``plan``
``(n + 1, dof)``, ``shifts`` (effective onset shift per note [s]) and a JSON ``meta`` string with the score, kit,
control period, count-in, tail, chosen styles, stroke gains and settings); :func:`load_trajectory` reads and checks it
(:class:`TrajectoryError` otherwise).

Modules
-------
:mod:`~blend_rl.drum.trajopt.setup` (settings, :class:`DrumSetup`), :mod:`~blend_rl.drum.trajopt.fk` (torch
forward kinematics), :mod:`~blend_rl.drum.trajopt.objective` (:class:`PlanProblem`, the optimiser),
:mod:`~blend_rl.drum.trajopt.servo` (servo targets), :mod:`~blend_rl.drum.trajopt.optimise` (calibration, styles,
timing rounds: :func:`optimise_score`), :mod:`~blend_rl.drum.trajopt.files` (``trajectory.npz``); playing a
trajectory or a policy is :mod:`blend_rl.drum.playback`, which imports nothing of this package. Every public
name is importable from here (``from blend_rl.drum.trajopt import DrumSetup, optimise_score``).
"""

from __future__ import annotations

from blend_rl.drum.playback import Performance, play_episode, play_targets
from blend_rl.drum.trajopt.files import StoredTrajectory, kit_dict, load_trajectory, save_trajectory
from blend_rl.drum.trajopt.fk import tip_position_torch
from blend_rl.drum.trajopt.objective import PlanProblem, initial_plan, optimise_plan
from blend_rl.drum.trajopt.optimise import (
    TrajOptResult,
    calibrate_strokes,
    choose_styles,
    optimise_score,
    rate_bounded,
    retime_plan,
    scale_strokes,
)
from blend_rl.drum.trajopt.servo import servo_targets
from blend_rl.drum.trajopt.setup import (
    FORMAT,
    SKILLS_HINT,
    STYLE_SCALE_UP,
    TRAIN_HINT,
    VELOCITY_MS,
    DrumSetup,
    TrajectoryError,
    TrajOptSettings,
)
from blend_rl.paths import resolve_path

__all__ = [
    "FORMAT",
    "DrumSetup",
    "Performance",
    "SKILLS_HINT",
    "STYLE_SCALE_UP",
    "VELOCITY_MS",
    "PlanProblem",
    "TrajOptResult",
    "TrajOptSettings",
    "TrajectoryError",
    "TRAIN_HINT",
    "StoredTrajectory",
    "calibrate_strokes",
    "choose_styles",
    "initial_plan",
    "kit_dict",
    "load_trajectory",
    "optimise_plan",
    "optimise_score",
    "play_episode",
    "play_targets",
    "resolve_path",
    "rate_bounded",
    "retime_plan",
    "save_trajectory",
    "scale_strokes",
    "servo_targets",
    "tip_position_torch",
]
