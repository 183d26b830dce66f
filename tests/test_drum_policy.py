"""The learned drumming policy: per-pad reward split, absolute actions, the neural drum env, drum_sac / drum_blend
runs with validation F1 and video, and evaluate.py on policy runs (including the shipped default policy)."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.envs.drumkit.env import DrumKitEnv
from blend_rl.envs.drumkit.wam import strike_postures
from blend_rl.run import BlendError
from blend_rl.schema import register_configs
from tests.conftest import compose_config

REPO = Path(__file__).resolve().parents[1]
SKILLS = str(REPO / "data" / "drum" / "skills.pt")
# A few hundred frames: enough to exercise every part (updates, evaluation, video, policy.pt), not to learn.
TINY = [
    "algo.frames=300",
    "algo.init_random_frames=100",
    "algo.eval_every=300",
    "algo.eval_episodes=1",
    "algo.batch_size=32",
    "algo.pretrain_updates=20",
    "algo.demo_limit=8",
    "env.random_duration_s=2.0",
    "progress=false",
]
DEMOS = REPO / "data" / "drum" / "planner_demos.npz"
register_configs()


def cli(script, *args, cwd=REPO):
    return subprocess.run(
        [sys.executable, str(REPO / script), *args], cwd=cwd, capture_output=True, text=True, timeout=600
    )


def eval_cfg(overrides):
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base="1.3"):
        return compose(config_name="evaluate", overrides=overrides + ["progress=false"])


# ------------------------------------------------------------------------------------------------- env side


def _towards(env, goal):
    return np.clip((goal - env._target) / env.max_delta, -1.0, 1.0).astype(np.float32)


def test_pad_reward_terms_split_the_reward_by_pad():
    env = DrumKitEnv(
        score=[[0.5, "snare", 100], [1.2, "tom", 90]],
        skills=SKILLS,
        init_noise=0.0,
        reward_weights={"promp": 1e-3, "vaj": 2e-3, "hit": 10.0, "wrong": 5.0},
    )
    env.reset(seed=0)
    # Strike the tom while the snare note is open: a wrong-pad hit that lands on the tom (tom's error), and the
    # snare note is then missed (snare's error).
    hi, lo = strike_postures(env.kit, "tom")
    goal, sums, truncated, gap = hi, {}, False, 0.0
    while not truncated:
        if env.score_time >= 0.41:
            goal = lo
        _, reward, _, truncated, info = env.step(_towards(env, goal))
        pad_terms, terms = info["pad_reward_terms"], info["reward_terms"]
        gap = max(gap, abs(sum(pad_terms.values()) - reward))
        assert pad_terms["vaj"] == pytest.approx(2e-3 * terms["vaj"])
        assert pad_terms["promp_snare"] + pad_terms["promp_tom"] == pytest.approx(1e-3 * terms["promp"])
        for k, v in pad_terms.items():
            sums[k] = sums.get(k, 0.0) + v
        if info["hits"]:
            goal = hi
    assert gap < 1e-9
    assert sorted(sums) == ["hit_snare", "hit_tom", "promp_snare", "promp_tom", "vaj", "wrong_snare", "wrong_tom"]
    assert sums["hit_snare"] == sums["hit_tom"] == 0.0
    assert sums["wrong_tom"] <= -5.0  # the tom strike (wrong pad), plus the tom note it came too early for
    assert sums["wrong_snare"] == pytest.approx(-5.0)  # the missed snare note
    assert sums["promp_snare"] != 0.0 and sums["promp_tom"] != 0.0


def test_absolute_actions_pick_a_posture_reached_at_bounded_speed():
    env = DrumKitEnv(action_mode="absolute", action_range=0.5, max_delta=0.05, init_noise=0.0)
    env.reset(seed=0)
    ready = env._target.copy()
    env.step(np.ones(7, dtype=np.float32))
    np.testing.assert_allclose(env._target - ready, np.minimum(0.05, env._abs_center + env._abs_half - ready))
    for _ in range(30):
        env.step(np.ones(7, dtype=np.float32))
    np.testing.assert_allclose(env._target, np.minimum(ready + 0.5, env._q_hi))  # the box edge, within limits
    env.step(np.zeros(7, dtype=np.float32))  # back towards the ready posture, again by <= max_delta
    assert np.all(np.abs(env._target - np.minimum(ready + 0.5, env._q_hi)) <= 0.05 + 1e-12)
    with pytest.raises(ValueError, match="action_mode must be 'delta' or 'absolute'"):
        DrumKitEnv(action_mode="velocity")
    with pytest.raises(ValueError, match="action_range must be > 0"):
        DrumKitEnv(action_mode="absolute", action_range=0.0)


def test_neural_drum_env_reads_pad_terms_and_trains_on_one_pad():
    from torchrl.envs.utils import check_env_specs

    from blend_rl.neural.envs import env_terms, make_env

    cfg = compose_config(["experiment=drum_sac", "env.random_duration_s=2.0"])
    assert env_terms(cfg.env) == ("vaj", "promp_snare", "hit_snare", "wrong_snare", "promp_tom", "hit_tom", "wrong_tom")
    env = make_env(cfg.env, seed=0)
    check_env_specs(env)
    td = env.rollout(150)
    terms = td.get(("next", "reward_terms"))
    total = sum(terms.get(k) for k in terms.keys())
    torch.testing.assert_close(total, td.get(("next", "reward")), rtol=1e-4, atol=1e-3)

    snare = make_env(
        compose_config(["experiment=drum_sac", "env.random_duration_s=2.0", "env.subreward=snare"]).env, seed=0
    )
    td = snare.rollout(150)
    t = td.get(("next", "reward_terms"))
    expected = t.get("promp_snare") + t.get("hit_snare") + t.get("wrong_snare") + 0.5 * t.get("vaj")
    torch.testing.assert_close(td.get(("next", "reward")), expected)


def test_validation_scores_are_fixed_and_within_the_training_limits():
    from blend_rl.drum.policy import validation_scores

    env = DrumKitEnv(random_duration_s=8.0)
    a, b = validation_scores(env, 3), validation_scores(env, 3)
    assert [s.notes for s in a] == [s.notes for s in b] and len({s.notes for s in a}) == 3
    for s in a:
        times = [n.time_s for n in s.notes]
        assert len(times) > 3 and max(times) < 8.0 and min(np.diff(times)) >= 0.25 - 1e-9
        assert {n.pad for n in s.notes} <= {"snare", "tom"}


# --------------------------------------------------------------------------------------------------- runs


@pytest.fixture(scope="module")
def policy_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("drum_sac") / "run"
    out = cli("train.py", "experiment=drum_sac", *TINY, "env.eval_video_s=1.0", f"hydra.run.dir={run_dir}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "validation scores: F1" in out.stdout
    return run_dir


def test_shipped_planner_demos_replay_to_the_planners_performance():
    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.metrics import evaluate_performance
    from blend_rl.drum.planner_demonstrations import load_demos
    from blend_rl.drum.policy import make_drum_env
    from blend_rl.envs.drumkit.score import Note, Score

    options = drumkit_options(compose_config(["experiment=drum_sac"]).env)
    demos = load_demos(DEMOS, options)
    f1 = demos["meta"]["planner"]["f1"]
    assert len(demos["scores"]) >= 16 and np.mean(f1) >= 0.97 and min(f1) >= 0.85
    env = make_drum_env(options)
    pads = env.pad_names
    for notes, actions in list(zip(demos["scores"], demos["actions"], strict=True))[:2]:
        score = Score(tuple(Note(t, pads[int(p)], int(v)) for t, p, v in notes))
        env.reset(options={"score": score})
        assert env.episode_steps == len(actions) and np.abs(actions).max() <= 1.0
        for a in actions:
            env.step(a)
        assert evaluate_performance(score, env.hits, pads=pads)["f1"] >= 0.9


@pytest.mark.slow
def test_planner_demos_round_trip_and_refuse_other_settings(tmp_path):
    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.planner_demonstrations import DemoError, load_demos, make_planner_demos, save_demos

    cfg = compose_config(["experiment=drum_sac", "env.random_duration_s=1.5"])
    tcfg = compose_config(["experiment=drum_trajopt", "algo.iterations=100", "algo.calibration_iterations=30"])
    from omegaconf import OmegaConf

    options = drumkit_options(cfg.env)
    demos = make_planner_demos(options, OmegaConf.to_container(tcfg.algo), n_scores=1)
    path = save_demos(tmp_path / "d.npz", demos)
    back = load_demos(path, options)
    np.testing.assert_array_equal(back["actions"][0], demos["actions"][0])
    assert back["meta"]["env"]["control_hz"] == 50.0
    with pytest.raises(DemoError, match=r"other env settings \(control_hz: file 50.0, run 100.0\).*planner_demos"):
        load_demos(path, {**options, "control_hz": 100.0})
    with pytest.raises(DemoError, match="does not exist.*python -m blend_rl.drum.planner_demonstrations"):
        load_demos(tmp_path / "missing.npz")
    (tmp_path / "bad.npz").write_bytes(b"junk")
    with pytest.raises(DemoError, match="cannot read"):
        load_demos(tmp_path / "bad.npz")
    with pytest.raises(DemoError, match="action_mode=absolute"):
        make_planner_demos({**options, "action_mode": "delta"}, {}, n_scores=1)
    # --merge: two files of the same settings concatenate (parts recorded); other settings are refused
    from blend_rl.drum.planner_demonstrations import main, merge_demos

    assert main(["--merge", str(path), str(path), "--out", str(tmp_path / "m.npz")]) == 0
    merged = load_demos(tmp_path / "m.npz", options)
    assert len(merged["scores"]) == 2 and [p["scores"] for p in merged["meta"]["parts"]] == [1, 1]
    np.testing.assert_array_equal(merged["actions"][1], demos["actions"][0])
    assert merged["meta"]["parts"][0]["generator"]["random_duration_s"] == 1.5
    other = dict(demos, meta={**demos["meta"], "env": {**demos["meta"]["env"], "control_hz": 100.0}})
    save_demos(tmp_path / "o.npz", other)
    with pytest.raises(DemoError, match="other env settings"):
        merge_demos([path, tmp_path / "o.npz"])


def test_planner_demo_overrides_go_to_the_env_or_the_planner():
    from blend_rl.drum.planner_demonstrations import split_overrides

    env, planner = split_overrides(
        ["env.random_sustain_prob=1.0", "algo.follow_velocity=false", "seed=3", "+algo.timing_iterations=2"]
    )
    assert env == ["env.random_sustain_prob=1.0", "seed=3"]
    assert planner == ["algo.follow_velocity=false", "+algo.timing_iterations=2"]


@pytest.mark.slow
def test_subskill_demos_play_only_their_pad_and_keep_the_whole_score(tmp_path):
    from omegaconf import OmegaConf

    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.planner_demonstrations import DemoError, _one, make_planner_demos
    from blend_rl.drum.policy import make_drum_env
    from blend_rl.envs.drumkit.score import Note, Score

    options = drumkit_options(compose_config(["experiment=drum_sac"]).env)
    settings = OmegaConf.to_container(
        compose_config(["experiment=drum_trajopt", "algo.iterations=100", "algo.calibration_iterations=30"]).algo
    )
    notes = [[0.5, "snare", 100], [1.0, "tom", 100], [1.5, "snare", 90]]
    demo = _one((options, settings, notes, 0, ["snare"]))
    assert [int(n[1]) for n in demo["notes"]] == [0, 1, 0]  # the stored score keeps the tom note
    env = make_drum_env(options)
    score = Score(tuple(Note(t, p, v) for t, p, v in notes))
    env.reset(options={"score": score})
    for a in demo["actions"]:
        env.step(a)
    assert {h.pad for h in env.hits} == {"snare"}  # the tom note is ignored, the snare notes are played
    rest = _one((options, settings, [[0.5, "snare", 100]], 1, ["tom"]))  # nothing on the tom: rest throughout
    assert np.ptp(rest["actions"], axis=0).max() == 0.0 and rest["timing_mean_abs_ms"] is None
    with pytest.raises(DemoError, match=r"play_pads \['ride'\]: the kit's pads are \['snare', 'tom'\]"):
        make_planner_demos(options, settings, n_scores=1, play_pads=["ride"])


def test_demo_share_of_the_batch():
    from blend_rl.neural.demo_replay import online_batch_size

    assert online_batch_size(compose_config(["experiment=drum_sac"]).algo) == 192
    assert online_batch_size(compose_config(["experiment=drum_sac", "algo.demos=null"]).algo) == 256
    with pytest.raises(ValueError, match="demo_ratio=1.0 must be in"):
        online_batch_size(compose_config(["experiment=drum_sac", "algo.demo_ratio=1.0"]).algo)


def test_demo_limit_takes_the_first_demonstrations():
    from blend_rl.drum.planner_demonstrations import load_demos
    from blend_rl.neural.demo_replay import demo_buffer

    rb = demo_buffer(compose_config(["experiment=drum_sac", "algo.demo_limit=2"]))
    steps = [len(a) for a in load_demos(DEMOS)["actions"][:2]]
    assert len(rb) == sum(steps)  # every step of the first two performances, nothing else
    with pytest.raises(ValueError, match="demo_limit=0"):
        demo_buffer(compose_config(["experiment=drum_sac", "algo.demo_limit=0"]))


class _LinearValue:
    """A SoftValue with a known potential, Phi(s) = 0.1 * sum(s) (what ValueShaping reads of a sub-policy)."""

    alpha = 0.01

    def value(self, obs):
        return 0.1 * obs.sum(-1)

    def log_prob(self, obs, action):
        return torch.zeros(obs.shape[:-1])


def test_demonstrations_are_shaped_in_batched_passes(monkeypatch):
    """Env-side value shaping reaches the demonstrations too, applied to the replayed batch in chunks: every
    transition gets r + gamma (1 - terminated) Phi(s') - Phi(s) of its own raw reward, which it keeps."""
    import blend_rl.neural.demo_replay as demos_module
    from blend_rl.neural.demo_replay import demo_buffer
    from blend_rl.shaping.transform import ValueShaping

    monkeypatch.setattr(demos_module, "SHAPING_CHUNK", 100)  # several chunks, the last one partial
    cfg = compose_config(["experiment=drum_sac", "algo.demo_limit=1"])
    plain = demo_buffer(cfg)
    shaped = demo_buffer(cfg, transforms=[ValueShaping([_LinearValue()], gamma=float(cfg.algo.gamma))])
    p, s = plain.storage[: len(plain)], shaped.storage[: len(shaped)]
    assert torch.equal(s["observation"], p["observation"]) and torch.equal(s["action"], p["action"])
    assert torch.equal(s["next", "reward_raw"], p["next", "reward"])
    phi = 0.1 * p["observation"].sum(-1, keepdim=True)
    phi_next = 0.1 * p["next", "observation"].sum(-1, keepdim=True)
    not_done = (~p["next", "terminated"]).float()
    expected = p["next", "reward"] + float(cfg.algo.gamma) * not_done * phi_next - phi
    torch.testing.assert_close(s["next", "reward"], expected)
    assert not torch.equal(s["next", "reward"], p["next", "reward"])


@pytest.mark.slow
def test_drum_sac_logs_validation_figures_and_video(policy_run):
    metrics = json.loads((policy_run / "metrics.json").read_text())
    assert metrics["status"] == "completed" and metrics["env"] == "drumkit"
    last = metrics["evals"][-1]
    assert {"f1", "timing_mean_abs_ms", "velocity_error", "missed"} <= set(last)
    entry = metrics["modes"]["none"]
    assert {"final_f1", "best_f1", "frames_to_f1_0.9", "frames_to_f1_0.95"} <= set(entry)
    assert 0.0 <= entry["final_f1"] <= 1.0
    assert (policy_run / "policy.pt").is_file()
    best = torch.load(policy_run / "policy_best.pt", weights_only=True)  # the best validation F1 so far
    assert best["frames"] == max(metrics["evals"], key=lambda e: e["f1"])["frames"]
    acc = EventAccumulator(str(policy_run), size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    assert {"eval/drum/f1", "eval/drum/missed", "eval/return", "pretrain/bc"} <= set(acc.Tags()["scalars"])
    videos = acc.Images("eval/video")  # TensorBoard stores videos as animated GIF "images"
    assert len(videos) == len(metrics["evals"]) and videos[0].encoded_image_string[:3] == b"GIF"


@pytest.mark.slow
def test_evaluate_plays_a_policy_run(policy_run, tmp_path):
    from blend_rl.drum.media import video_has_audio

    out_dir = tmp_path / "eval"
    out = cli(
        "evaluate.py",
        f"run={policy_run}",
        "score=[[0.0,snare,90],[0.6,tom,70]]",
        f"out={out_dir}",
        "video=true",
        "progress=false",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert "(learned policy)" in out.stdout and "F1" in out.stdout
    for name in ("hits.csv", "eval.json", "timeline.png", "performance.mp4"):
        assert (out_dir / name).is_file(), name
    ev = json.loads((out_dir / "eval.json").read_text())
    assert ev["source"] == "policy" and ev["n_notes"] == 2 and ev["run"] == str(policy_run)
    assert ev["policy_file"] == "policy.pt"
    assert video_has_audio(out_dir / "performance.mp4")
    out = cli("evaluate.py", f"run={policy_run}", "policy=best", f"out={tmp_path / 'best'}", "progress=false")
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads((tmp_path / "best" / "eval.json").read_text())["policy_file"] == "policy_best.pt"


@pytest.mark.slow
def test_policy_bench_selects_on_fresh_generator_scores(policy_run, tmp_path):
    from blend_rl.drum.policy import VALIDATION_SEED, validation_scores

    figures = []
    for i in range(2):
        out = cli(
            "bench/drum_policy.py",
            "--run",
            str(policy_run),
            "--no-planner",
            "--plays",
            "1",
            "--generated",
            "3",
            "--out",
            str(tmp_path / f"b{i}.json"),
        )
        assert out.returncode == 0, out.stderr[-3000:]
        assert "3 generated scores" in out.stdout
        figures.append(json.loads((tmp_path / f"b{i}.json").read_text())["summary"]["generated"])
    g = figures[0]
    assert figures[0] == figures[1]  # one seeded play each: the same figures every time
    assert g["scores"] == 3 and 0.0 <= g["f1_min"] <= g["f1"] <= 1.0 and g["seed"] == VALIDATION_SEED + 1
    env = DrumKitEnv(random_duration_s=8.0)  # not the validation scores
    assert not {s.notes for s in validation_scores(env, 8)} & {s.notes for s in validation_scores(env, 3, g["seed"])}


@pytest.mark.slow
def test_training_bench_projects_a_run_from_its_phases():
    out = cli(
        "bench/drum_training.py",
        "--threads",
        "1",
        "--repeats",
        "1",
        "--updates",
        "5",
        "--frames",
        "20",
        "--demos",
        "1",
        "--no-eval",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    lines = out.stdout.strip().splitlines()
    assert "80000 pre-training updates, 100000 frames" in out.stdout  # the run's own config
    projection = next(line for line in lines if line.startswith("1 thread(s):"))
    assert "updates/s" in projection and "projected run" in projection and "pre-training" in projection
    assert lines[-1] == "projected run time, 1 / 1 thread(s): 1.00"


def test_evaluate_refuses_unfit_policy_folders(policy_run, tmp_path):
    from blend_rl.experiments.drum_trajopt import evaluate_run

    blend = tmp_path / "blend"
    (blend / ".hydra").mkdir(parents=True)
    (blend / ".hydra" / "config.yaml").write_text("experiment_name: neural_blend\nenv: {kind: drumkit}\n")
    with pytest.raises(BlendError, match="drum_blend run holding several policies.*modes"):
        evaluate_run(eval_cfg([f"run={blend}"]))
    unfinished = tmp_path / "unfinished"
    (unfinished / ".hydra").mkdir(parents=True)
    (unfinished / ".hydra" / "config.yaml").write_text((policy_run / ".hydra" / "config.yaml").read_text())
    with pytest.raises(BlendError, match="holds no policy.pt.*experiment=drum_sac"):
        evaluate_run(eval_cfg([f"run={unfinished}"]))
    other_kit = tmp_path / "other_kit"
    (other_kit / ".hydra").mkdir(parents=True)
    text = (policy_run / ".hydra" / "config.yaml").read_text().replace("n_upcoming: 4", "n_upcoming: 2")
    (other_kit / ".hydra" / "config.yaml").write_text(text)
    (other_kit / "policy.pt").write_bytes((policy_run / "policy.pt").read_bytes())
    with pytest.raises(BlendError, match=r"expects observations of 47 .*its kit config gives 39 .*retrain it"):
        evaluate_run(eval_cfg([f"run={other_kit}"]))


@pytest.mark.slow
def test_evaluate_without_run_plays_the_shipped_policy(tmp_path):
    from blend_rl.drum.policy import shipped_policy_dir

    shipped = shipped_policy_dir()
    assert (shipped / "policy.pt").is_file() and (shipped / ".hydra" / "config.yaml").is_file()
    assert (shipped / "policy.pt").stat().st_size < 5_000_000  # small enough to live in the repository
    out = cli("evaluate.py", "score=[[0.0,snare,90],[0.6,tom,70],[1.2,snare,110]]", "progress=false", cwd=tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    ev = json.loads((tmp_path / "outputs" / "evaluate" / "inline_0" / "eval.json").read_text())
    assert ev["source"] == "policy" and Path(ev["run"]).resolve() == shipped.resolve() and ev["n_notes"] == 3
    again = cli(
        "evaluate.py",
        "score=[[0.0,snare,90],[0.6,tom,70],[1.2,snare,110]]",
        "progress=false",
        "out=again",
        cwd=tmp_path,
    )
    assert again.returncode == 0, again.stderr[-3000:]
    hits = (tmp_path / "outputs" / "evaluate" / "inline_0" / "hits.csv").read_text()
    assert (tmp_path / "again" / "hits.csv").read_text() == hits  # seeded start posture: the same performance


@pytest.mark.slow
def test_validation_figures_repeat_for_the_same_policy():
    from omegaconf import OmegaConf

    from blend_rl.drum.config import drumkit_options
    from blend_rl.drum.policy import DrumEvaluator, shipped_policy_dir
    from blend_rl.neural.checkpoint import load_policy

    policy = load_policy(shipped_policy_dir())
    options = drumkit_options(OmegaConf.load(shipped_policy_dir() / ".hydra" / "config.yaml").env)
    first, second = DrumEvaluator(options, 2, video_s=0), DrumEvaluator(options, 2, video_s=0)
    try:
        figures = first(policy)[0]
        assert figures["timing_mean_abs_ms"] is not None
        # every evaluation, and every run's evaluator, plays each score from the same seeded start posture
        assert first(policy)[0] == figures and second(policy)[0] == figures
    finally:
        first.close()
        second.close()


@pytest.mark.slow
def test_drum_blend_trains_subskills_then_every_mode(tmp_path):
    from blend_rl.drum.planner_demonstrations import load_demos, save_demos

    # each pad's sub-policy imitates its own file (algo.subpolicy_demos=<prefix>): here the tom's holds 2 scores
    demos = load_demos(DEMOS)
    save_demos(tmp_path / "pd_snare.npz", demos)
    save_demos(tmp_path / "pd_tom.npz", {**demos, "scores": demos["scores"][:2], "actions": demos["actions"][:2]})
    run_dir = tmp_path / "blend"
    out = cli(
        "train.py",
        "experiment=drum_blend",
        *TINY,
        "env.eval_video_s=0",
        "shaping.modes=[none,value,q_sum]",
        f"algo.subpolicy_demos={tmp_path / 'pd'}",
        f"hydra.run.dir={run_dir}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    used = {
        name: json.loads((run_dir / "subpolicies" / name / "metrics.json").read_text())["demos"]
        for name in ("snare", "tom")
    }
    assert [used[n]["file"] for n in ("snare", "tom")] == [str(tmp_path / f"pd_{n}.npz") for n in ("snare", "tom")]
    assert used["tom"]["transitions"] < used["snare"]["transitions"]  # 2 performances against 8 (algo.demo_limit)
    composite = json.loads((run_dir / "modes" / "none" / "metrics.json").read_text())["demos"]
    assert composite["file"] == "data/drum/planner_demos.npz" and composite["pretrain_updates"] == 20
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert metrics["subpolicies"]["names"] == ["snare", "tom"]
    assert set(metrics["modes"]) == {"none", "value", "q_sum"}
    for mode, entry in metrics["modes"].items():
        assert "final_f1" in entry and "frames_to_f1_0.9" in entry, mode
    sub = json.loads((run_dir / "subpolicies" / "snare" / "metrics.json").read_text())
    assert sub["subreward"] == "snare"
    assert "frames to F1 0.9" in out.stdout
    from blend_rl.report import main as report_main

    report_main([str(run_dir), "--out", str(tmp_path / "report")])
    text = (tmp_path / "report" / "report.md").read_text()
    assert "Frames to reach validation onset F1" in text and "| F1 0.9 | `value` |" in text


@pytest.mark.slow
def test_drum_blend_refuses_missing_subskill_demos_before_training(tmp_path):
    out = cli(
        "train.py",
        "experiment=drum_blend",
        *TINY,
        "shaping.modes=[value]",
        f"algo.subpolicy_demos={tmp_path / 'none'}",
        f"hydra.run.dir={tmp_path / 'run'}",
    )
    assert out.returncode == 2 and not (tmp_path / "run" / "subpolicies").exists()
    assert f"no demonstration file ['{tmp_path / 'none'}_snare.npz', '{tmp_path / 'none'}_tom.npz']" in out.stderr
    assert "python -m blend_rl.drum.planner_demonstrations --play-pads snare" in out.stderr
