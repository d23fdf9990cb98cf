"""Files from elsewhere run no code and damaged weights are refused: a dataset folder that
would need pickle, and a checkpoint whose tensor bytes changed after it was saved."""

from __future__ import annotations

import json
import pickle
import zipfile
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from tfp_bench.agents.checkpoint import REQUIRED, load_checkpoint, save_checkpoint, weights_sha256
from tfp_bench.training.dataset import load_dataset


class _Payload:
    """Unpickling it creates ``marker``: what a crafted pickle could do instead of that."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _crafted_dataset(root: Path, marker: Path) -> Path:
    """A dataset folder whose data holds a pickled non-tensor entry that creates ``marker``."""
    ds = root / "crafted"
    rows = TensorDict({"chunk": torch.zeros(4, 10, 7), "episode": torch.zeros(4, dtype=torch.int64)},
                      batch_size=[4])
    rows.set_non_tensor("note", {"a set, which tensordict pickles"})
    rows.memmap_(str(ds / "data"))
    (pickled,) = list((ds / "data").rglob("other.pickle"))
    pickled.write_bytes(pickle.dumps(_Payload(marker)))
    (ds / "meta.json").write_text(json.dumps({"env_id": "TFP/ObjectSwap-v0", "track": "state",
                                              "instructions": ["swap the red block and the blue block"]}))
    return ds


def test_payload_is_live(tmp_path):
    # the control: the crafted pickle really does run code when it is unpickled
    control = tmp_path / "control"
    pickle.loads(pickle.dumps(_Payload(control)))
    assert control.exists()


def test_dataset_that_needs_pickle_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "marker"
    ds = _crafted_dataset(tmp_path, marker)
    with pytest.raises(ValueError, match=r"refusing to load dataset .*crafted: it holds pickled data "
                                         r"\(data/note/other\.pickle\).*run arbitrary code"):
        load_dataset(ds)
    assert not marker.exists()


def test_pickle_is_refused_even_without_the_pickle_suffix_scan(tmp_path, monkeypatch):
    # tensordict itself is asked to load without pickle: a pickled entry the file scan
    # misses is refused too (and the error is a ValueError, not tensordict's RuntimeError)
    marker = tmp_path / "marker"
    ds = _crafted_dataset(tmp_path, marker)
    monkeypatch.setattr(Path, "rglob", lambda self, pattern: iter(()))
    with pytest.raises(ValueError, match=r"refusing to load dataset .*pickled data \(a pickled entry\)"):
        load_dataset(ds)
    assert not marker.exists()


def test_dataset_field_that_is_not_a_tensor_is_refused(tmp_path):
    ds = tmp_path / "json_field"
    rows = TensorDict({"chunk": torch.zeros(2, 10, 7)}, batch_size=[2])
    rows.set_non_tensor("note", "a string, which tensordict stores as JSON")
    rows.memmap_(str(ds / "data"))
    (ds / "meta.json").write_text("{}")
    with pytest.raises(ValueError, match=r"has field\(s\) \['note'\] that are not tensors"):
        load_dataset(ds)


def test_dataset_without_data_folder(tmp_path):
    (tmp_path / "meta.json").write_text("{}")
    with pytest.raises(ValueError, match=r"is not a tfp-bench dataset \(no data/ folder\)"):
        load_dataset(tmp_path)


# ------------------------------------------------------------------ checkpoints
WEIGHTS = torch.arange(4096, dtype=torch.float32) / 7.0


def _payload() -> dict:
    filler = {k: None for k in REQUIRED if k not in ("format", "version")}
    return {**filler, "agent": "tfp", "env_id": "TFP/ObjectSwap-v0", "track": "state",
            "state_dict": {"layer.weight": WEIGHTS.clone(), "layer.bias": torch.ones(3)}}


def _flip_tensor_bytes(path: Path, n: int = 64) -> None:
    """Flip ``n`` bytes in the middle of ``WEIGHTS``' data inside the checkpoint zip."""
    raw = bytearray(path.read_bytes())
    start = bytes(raw).find(WEIGHTS.numpy().tobytes())
    assert start > 0
    with zipfile.ZipFile(path) as z:  # the stretch lies in a tensor record, not in data.pkl
        (rec,) = [i for i in z.infolist() if i.filename.endswith("data.pkl")]
        assert start > rec.header_offset + rec.compress_size
    at = start + WEIGHTS.numel() * 4 // 2
    for i in range(at, at + n):
        raw[i] ^= 0xFF
    path.write_bytes(bytes(raw))


def test_checkpoint_records_and_checks_weights_sha256(tmp_path):
    path = save_checkpoint(tmp_path / "ok.pt", _payload())
    ck = load_checkpoint(path)
    assert ck["weights_sha256"] == weights_sha256(_payload()["state_dict"])
    torch.testing.assert_close(ck["state_dict"]["layer.weight"], WEIGHTS)


def test_checkpoint_with_flipped_tensor_bytes_is_refused(tmp_path):
    path = save_checkpoint(tmp_path / "damaged.pt", _payload())
    _flip_tensor_bytes(path)
    # torch itself reads the damaged file without complaint ...
    raw = torch.load(path, map_location="cpu", weights_only=True)
    assert not torch.equal(raw["state_dict"]["layer.weight"], WEIGHTS)
    # ... the recorded sha256 does not
    with pytest.raises(ValueError, match=r"corrupt checkpoint .*damaged\.pt: weights do not match their "
                                         r"recorded sha256: the file was modified or damaged"):
        load_checkpoint(path)


def test_checkpoint_with_edited_recorded_hash_is_refused(tmp_path):
    payload = _payload()
    path = tmp_path / "edited.pt"
    torch.save({"format": "tfp-bench/checkpoint", "version": 1, **payload, "weights_sha256": "0" * 64}, path)
    with pytest.raises(ValueError, match=r"edited\.pt: weights do not match their recorded sha256"):
        load_checkpoint(path)


def test_checkpoint_without_recorded_hash_still_loads(tmp_path):
    # written by older code: no weights_sha256, so no check is possible
    path = tmp_path / "old.pt"
    torch.save({"format": "tfp-bench/checkpoint", "version": 1, **_payload()}, path)
    ck = load_checkpoint(path)
    assert "weights_sha256" not in ck
    torch.testing.assert_close(ck["state_dict"]["layer.weight"], WEIGHTS)


def test_checkpoint_state_dict_must_hold_tensors(tmp_path):
    path = tmp_path / "odd.pt"
    torch.save({"format": "tfp-bench/checkpoint", "version": 1,
                **_payload(), "state_dict": {"layer.weight": [1.0, 2.0]}}, path)
    with pytest.raises(ValueError, match=r"corrupt checkpoint .*odd\.pt: state_dict entry 'layer.weight' "
                                         r"is not a named tensor"):
        load_checkpoint(path)


# ------------------------------------------------------------------ memory traces
def _trace(tmp_path: Path) -> Path:
    from tfp_bench.harness.memory_trace import write_trace

    data = TensorDict({"dt": torch.full((4,), 0.5), "query_step": torch.arange(4), "stage": torch.zeros(4, dtype=torch.long),
                       "success": torch.zeros(4, dtype=torch.bool), "h": torch.randn(4, 8),
                       "event_chunk": torch.tensor([1, 2]), "event_step": torch.tensor([7, 13])}, batch_size=[])
    return write_trace(tmp_path, 5, data, ("grasp", "place"), {"agent": "tfp"})


def test_a_recorded_trace_reads_back_whole(tmp_path):
    from tfp_bench.harness.memory_trace import read_trace

    _trace(tmp_path)
    tr = read_trace(tmp_path, 5, True)
    assert tr.names == ("grasp", "place") and tr.queries == 4 and tr.get("h").shape == (4, 8)
    assert tr.meta == {"agent": "tfp"} and tr.get("event_step").tolist() == [7, 13]


def _edit_layout(folder: Path, edit) -> None:
    layout = json.loads((folder / "meta.json").read_text())
    edit(layout)
    (folder / "meta.json").write_text(json.dumps(layout))


@pytest.mark.parametrize("attack,says", [
    ("truncated_h", "a truncated or altered trace"),
    ("emptied_dt", "a truncated or altered trace"),
    ("huge_shape", "more than a trace entry's"),
    ("no_names", "'names' must be a list"),
    ("complex_dtype", "dtype must be one of"),
    ("class_os_system", None),
    ("pickled_entry", "dtype must be one of"),
    ("short_events", "one per event name"),
    ("not_json", "not JSON"),
])
def test_a_hostile_trace_folder_runs_nothing_changes_nothing_and_is_refused_clearly(attack, says, tmp_path):
    from tfp_bench.harness.memory_trace import read_trace

    folder = _trace(tmp_path)
    marker = tmp_path / "ran"
    if attack == "truncated_h":
        (folder / "h.memmap").write_bytes((folder / "h.memmap").read_bytes()[:40])
    elif attack == "emptied_dt":
        (folder / "dt.memmap").write_bytes(b"")
    elif attack == "huge_shape":
        _edit_layout(folder, lambda m: m["h"].update(shape=[2**30, 2**10]))
    elif attack == "no_names":
        (folder / "events.json").write_text(json.dumps({"agent": "tfp"}))
    elif attack == "complex_dtype":
        _edit_layout(folder, lambda m: m["h"].update(dtype="torch.complex64"))
    elif attack == "class_os_system":
        _edit_layout(folder, lambda m: m.update(_class="os:system", _type="<class 'os.system'>"))
    elif attack == "pickled_entry":
        (folder / "evil.pickle").write_bytes(pickle.dumps(_Payload(marker)))
        _edit_layout(folder, lambda m: m.update(evil={"type": "pickle", "dtype": None, "shape": [1]}))
    elif attack == "short_events":
        (folder / "events.json").write_text(json.dumps({"names": ["grasp"]}))
    elif attack == "not_json":
        (folder / "meta.json").write_bytes(b"\xff\xfe not json")
    sizes = {p.name: p.stat().st_size for p in folder.iterdir()}
    if says is None:
        assert read_trace(tmp_path, 5, True).queries == 4    # the class names are never imported
    else:
        with pytest.raises(ValueError, match=says):
            read_trace(tmp_path, 5, True)
    assert not marker.exists()
    assert {p.name: p.stat().st_size for p in folder.iterdir()} == sizes   # read only: nothing grown back


# ------------------------------------------------------------------ HDF5 demonstrations
def _demo_file(path: Path, **datasets) -> Path:
    import h5py
    import numpy as np

    with h5py.File(path, "w") as h:
        d = h.create_group("data").create_group("demo_0")
        for key, make in {"actions": lambda g: g.create_dataset("actions", data=np.zeros((3, 7))),
                          "states": lambda g: g.create_dataset("states", data=np.zeros((3, 5))),
                          **datasets}.items():
            if make is not None:
                make(d)
    return path


@pytest.mark.parametrize("attack,says", [
    ("declared_huge", "rows, expected 1 to 100000"),
    ("external_storage", "outside this file"),
    ("empty_demo", "has 0 rows"),
    ("empty_dones", "dones has 0 rows"),
    ("string_actions", "expected real numbers"),
    ("compound_actions", "expected real numbers"),
    ("external_link", "links are not followed"),
    ("nan_actions", "NaN or inf"),
])
def test_a_hostile_demonstration_file_is_refused_before_anything_is_allocated(attack, says, tmp_path):
    import h5py
    import numpy as np

    from tfp_bench.training.hdf5_demos import read_demos

    secret = tmp_path / "secret.bin"
    secret.write_bytes(np.arange(21, dtype=np.float64).tobytes())
    makers = {
        "declared_huge": {"actions": lambda g: g.create_dataset("actions", shape=(2**30, 7), dtype="f8",
                                                                fillvalue=1.0, chunks=(1024, 7))},
        "external_storage": {"actions": lambda g: g.create_dataset("actions", shape=(3, 7), dtype="f8",
                                                                   external=[(str(secret), 0, 168)])},
        "empty_demo": {"actions": lambda g: g.create_dataset("actions", shape=(0, 7), dtype="f8"),
                       "states": lambda g: g.create_dataset("states", shape=(0, 5), dtype="f8")},
        "empty_dones": {"dones": lambda g: g.create_dataset("dones", shape=(0,), dtype="f8")},
        "string_actions": {"actions": lambda g: g.create_dataset("actions", data=np.array([["a"] * 7] * 3, "S1"))},
        "compound_actions": {"actions": lambda g: g.create_dataset(
            "actions", data=np.zeros((3, 7), dtype=[("x", "f8"), ("y", "i4")])[:, :].view(np.recarray))},
        "external_link": {"states": lambda g: g.__setitem__("states", h5py.ExternalLink(str(secret), "/x"))},
        "nan_actions": {"actions": lambda g: g.create_dataset("actions", data=np.full((3, 7), np.nan))},
    }
    path = _demo_file(tmp_path / f"{attack}.hdf5", **makers[attack])
    assert path.stat().st_size < 200_000
    with pytest.raises(ValueError, match=says):
        read_demos(path)
