"""Demonstration datasets collected through the executor."""

from __future__ import annotations

import pytest
import torch

from tfp_bench.training.dataset import collect, load_dataset
from tfp_bench.harness.executor import ExecutorConfig
from tfp_bench.core.seeds import TEST_SEED_START


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds") / "counting"
    meta = collect("TFP/CountingPickPlace-v0", 2, out, executor=ExecutorConfig(schedule="adaptive"))
    return out, meta


def test_fields_and_episode_structure(dataset):
    out, meta = dataset
    data, meta2 = load_dataset(out)
    assert meta == meta2 and meta["expert_success"] == 2
    assert max(meta["seeds"]) < TEST_SEED_START  # training seeds only
    assert data.batch_size[0] == meta["queries"]
    assert data.get("chunk").shape[1:] == (10, 7)
    for ep in range(2):
        rows = data[data.get("episode") == ep]
        assert rows.get("query").tolist() == list(range(rows.batch_size[0]))
        assert rows.get("is_init").squeeze(-1).tolist() == [True] + [False] * (rows.batch_size[0] - 1)
        executed = rows.get("executed")
        assert int(executed.sum()) == 450
        # dt at a query is the previous query's executed steps x control_dt; H x dt at the first
        dt = rows.get("dt").squeeze(-1)
        assert dt[0].item() == pytest.approx(0.5)
        torch.testing.assert_close(dt[1:], executed[:-1].float() * 0.05)
        assert set(rows.get("instruction_id").tolist()) <= set(range(len(meta["instructions"])))


def test_collection_is_deterministic(dataset, tmp_path):
    _, meta = dataset
    again = collect("TFP/CountingPickPlace-v0", 2, tmp_path / "again")
    assert again["sha256"] == meta["sha256"]


def test_not_a_dataset(tmp_path):
    with pytest.raises(ValueError, match=r"is not a tfp-bench dataset \(no meta.json\)"):
        load_dataset(tmp_path)


def test_collected_dataset_loads_without_pickle(dataset):
    # collect writes tensors only (everything else is JSON in meta.json): nothing to unpickle
    out, _ = dataset
    assert not list(out.rglob("*.pickle"))
    data, _ = load_dataset(out)
    assert all(isinstance(data.get(k), torch.Tensor) for k in data.keys())
