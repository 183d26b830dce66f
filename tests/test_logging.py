"""The Logger: TensorBoard scalars, CSV, hyperparameters, and resumed runs without doubled curves."""

import time

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from blend_rl.logging import Logger, flatten_config


def test_resumed_run_replaces_the_interrupted_stretch(tmp_path):
    first = Logger(tmp_path, ["tensorboard", "csv"])
    for step in range(11):
        first.scalar("eval/return", step, step)
    first.close()
    # the run was killed after step 10; its last checkpoint was at step 5, so steps 5..10 are logged again
    second = Logger(tmp_path, ["tensorboard", "csv"], purge_step=5)
    for step in range(5, 13):
        second.scalar("eval/return", 100 + step, step)
    second.close()
    acc = EventAccumulator(str(tmp_path))
    acc.Reload()
    seen = [(e.step, e.value) for e in acc.Scalars("eval/return")]
    assert [s for s, _ in seen] == list(range(13))
    assert dict(seen)[7] == 107.0
    rows = (tmp_path / "scalars.csv").read_text().splitlines()
    assert rows[0] == "tag,step,value" and rows.count("tag,step,value") == 1 and len(rows) == 1 + 11 + 8


def test_a_session_started_in_the_same_second_sorts_after_the_earlier_one(tmp_path):
    # TensorBoard reads a folder's event files in name order; the name starts with the whole second, and within
    # one second the trailing counter sorts as text (...9 after ...10): a resumed session must start a later second
    earlier = tmp_path / f"events.out.tfevents.{int(time.time())}.host.1.9"
    earlier.write_bytes(b"")
    Logger(tmp_path, ["tensorboard"]).close()
    names = sorted(p.name for p in tmp_path.glob("events.out.tfevents.*"))
    assert len(names) == 2 and names[0] == earlier.name
    assert int(names[1].split(".")[3]) > int(earlier.name.split(".")[3])


def test_hparams_and_flatten(tmp_path):
    assert flatten_config({"a": {"b": 1, "c": [1, 2]}, "d": None}) == {"a.b": 1, "a.c": "[1, 2]", "d": "None"}
    log = Logger(tmp_path)
    log.hparams({"algo": {"alpha": 0.1}}, {"hparams/none/auc": 1.5, "hparams/none/steps_to_99pct": None})
    log.close()
    acc = EventAccumulator(str(tmp_path))
    acc.Reload()
    assert "hparams/none/auc" in acc.Tags()["scalars"]
