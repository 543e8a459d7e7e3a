"""MCAP topics, writer, reader and summary."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

from sweep.mcaplog import TOPICS, McapLog, check_message, format_summary, read, summary

T0 = 1_700_000_000_000_000_000


def epoch_message(epoch: int) -> dict:
    return {
        "job_key": "0123456789abcdef",
        "model_id": "3x200-relu-celu-relu-full-s0",
        "epoch": np.int64(epoch),
        "loss": np.float32(0.25),
        "loss_per_variable": {"L0_1": np.float64(0.125), "Fx_1": float("nan")},
        "lr": 1e-3,
        "elapsed_s": 0.5 * epoch,
    }


SCORE = {
    "model_id": "m",
    "dataset_id": "verify-21",
    "metrics": {"L0_1": {"mae": 1e-4, "max": 3e-3}},
    "newton_success": 0.97,
    "mean_iter": 4.2,
    "max_iter": 12,
    "predict_us": 0.8,
}


def write_sample(path: Path) -> None:
    with McapLog(path) as log:
        for epoch in range(5):
            log.write("/train/epoch", epoch_message(epoch), log_time_ns=T0 + epoch * 10**9)
        log.write("/score/model", SCORE, log_time_ns=T0 + 10 * 10**9)


def test_round_trip_with_mcap_reader(tmp_path: Path):
    path = tmp_path / "job.mcap"
    write_sample(path)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        info = reader.get_summary()
        assert info is not None and info.statistics.message_count == 6
        assert {c.compression for c in info.chunk_indexes} == {"zstd"}
        assert {s.encoding for s in info.schemas.values()} == {"jsonschema"}
        assert {c.message_encoding for c in info.channels.values()} == {"json"}
        schema = next(s for s in info.schemas.values() if s.name == "cdpr.train.epoch")
        assert json.loads(schema.data) == TOPICS["/train/epoch"]
        raw = [(c.topic, json.loads(m.data)) for _, c, m in reader.iter_messages()]
    messages = list(read(path))
    assert [(t, m) for t, m, _ in messages] == raw
    assert [t for _, _, t in messages] == [T0 + e * 10**9 for e in range(5)] + [T0 + 10**10]
    first = messages[0][1]
    assert first["epoch"] == 0 and first["loss"] == 0.25
    assert first["loss_per_variable"] == {"L0_1": 0.125, "Fx_1": None}  # NaN -> null
    assert messages[-1] == ("/score/model", SCORE, T0 + 10**10)
    assert [m["epoch"] for _, m, _ in read(path, topics=["/train/epoch"])] == list(range(5))
    assert [t for t, _, _ in read(path, topics="/score/model")] == ["/score/model"]


def test_summary(tmp_path: Path):
    path = tmp_path / "job.mcap"
    write_sample(path)
    info = summary(path)
    assert info["messages"] == 6
    assert info["topics"] == {
        "/score/model": {"messages": 1, "schema": "cdpr.score.model", "encoding": "json"},
        "/train/epoch": {"messages": 5, "schema": "cdpr.train.epoch", "encoding": "json"},
    }
    assert (info["start_ns"], info["end_ns"]) == (T0, T0 + 10**10)
    assert info["start"] == "2023-11-14T22:13:20+00:00"
    assert info["duration_s"] == 10.0
    text = format_summary(info)
    assert "/train/epoch" in text and "messages:  6" in text and "10.000 s" in text


def test_summary_without_statistics_scans(tmp_path: Path):
    path = tmp_path / "plain.mcap"
    with open(path, "wb") as f:
        writer = Writer(f, use_statistics=False, use_summary_offsets=False)
        writer.start()
        schema = writer.register_schema("s", "jsonschema", b"{}")
        channel = writer.register_channel("/x", "json", schema)
        for t in (5, 3, 9):
            writer.add_message(channel, log_time=t, data=b"{}", publish_time=t)
        writer.finish()
    info = summary(path)
    assert info["messages"] == 3
    assert (info["start_ns"], info["end_ns"]) == (3, 9)
    assert info["topics"]["/x"]["messages"] == 3


def test_empty_log(tmp_path: Path):
    path = tmp_path / "empty.mcap"
    with McapLog(path):
        pass
    info = summary(path)
    assert info["messages"] == 0 and info["start"] is None and info["topics"] == {}
    assert "topics:    0" in format_summary(info)
    assert list(read(path)) == []


@pytest.mark.parametrize(
    "topic, message, match",
    [
        ("/train/nope", {}, "unknown MCAP topic"),
        ("/synth/step", {"step": 1, "candidate": "S_r"}, "missing required keys"),
        ("/data/summary", {"dataset_id": "d", "rows": "9", "counts": {}}, "rows: expected int"),
        ("/data/summary", {"dataset_id": "d", "rows": 1.5, "counts": {}}, "expected integer"),
        ("/data/summary", {"dataset_id": "d", "rows": True, "counts": {}}, "expected integer"),
        ("/data/summary", {"dataset_id": "d", "rows": 1, "counts": {"ok": 0.5}}, "counts.ok"),
        ("/synth/strategy", {"guesses": ["S_r", 3], "heldout": {}}, r"guesses\[1\]"),
        ("/synth/strategy", {"guesses": "S_r", "heldout": {}}, "expected array"),
    ],
)
def test_schema_violations_raise(tmp_path: Path, topic: str, message: dict, match: str):
    with pytest.raises(ValueError, match=match):
        check_message(topic, message)
    path = tmp_path / "bad.mcap"
    with McapLog(path) as log:
        with pytest.raises(ValueError, match=match):
            log.write(topic, message)
    assert summary(path)["messages"] == 0


def test_valid_messages_of_every_topic(tmp_path: Path):
    examples = {
        "/train/epoch": epoch_message(1),
        "/score/model": SCORE,
        "/synth/step": {
            "step": 0,
            "candidate": "mix(S_r,nn3)",
            "newly_solved": 120,
            "cumulative_failures": 7,
            "expected_cost": 3.5,
        },
        "/synth/strategy": {"guesses": ["nn3", "S_r"], "heldout": {"success": 1.0}},
        "/data/summary": {"dataset_id": "d", "rows": np.int32(10), "counts": {"ok": 9.0}},
    }
    assert set(examples) == set(TOPICS)
    path = tmp_path / "all.mcap"
    with McapLog(path) as log:
        for topic, message in examples.items():
            log.write(topic, {**message, "extra": "allowed"})
    assert sorted(summary(path)["topics"]) == sorted(TOPICS)


def test_exception_discards_the_file(tmp_path: Path):
    path = tmp_path / "job.mcap"
    with pytest.raises(RuntimeError, match="killed"):
        with McapLog(path) as log:
            log.write("/train/epoch", epoch_message(0))
            raise RuntimeError("killed")
    assert list(tmp_path.iterdir()) == []


def test_final_name_appears_only_on_close(tmp_path: Path):
    path = tmp_path / "job.mcap"
    log = McapLog(path)
    log.write("/train/epoch", epoch_message(0))
    assert not path.exists()
    log.close()
    assert summary(path)["messages"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["job.mcap"]
    with pytest.raises(ValueError, match="closed"):
        log.write("/train/epoch", epoch_message(1))
