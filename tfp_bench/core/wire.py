"""msgpack with NumPy arrays, in openpi's wire format (``openpi_client.msgpack_numpy``):
an array travels as ``{"__ndarray__": True, "data": <bytes>, "dtype": <dtype.str>,
"shape": [...]}`` and a NumPy scalar as ``{"__npgeneric__": True, "data": <value>,
"dtype": <dtype.str>}``, so a client written for openpi's policy servers reads what the
tfp-bench policy server sends. ``PROTOCOL`` names the message protocol spoken over it
(``tfp_bench.serving.server``).

Example:
    >>> import numpy as np
    >>> out = unpackb(packb({"a": np.arange(3, dtype=np.float32), "b": "x"}))
    >>> out["a"].dtype, out["a"].tolist(), out["b"]
    (dtype('float32'), [0.0, 1.0, 2.0], 'x')
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

#: the policy server's protocol version, sent in its first message
PROTOCOL = "tfp-bench-policy/2"  # 2: a reset carries the episode's streams, not its seed


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "OVU":  # object, void and unicode arrays have no fixed byte layout
            raise TypeError(f"cannot send a NumPy array of dtype {obj.dtype} (numbers and bools only)")
        return {"__ndarray__": True, "data": np.ascontiguousarray(obj).tobytes(), "dtype": obj.dtype.str,
                "shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return {"__npgeneric__": True, "data": obj.item(), "dtype": obj.dtype.str}
    return obj


def _decode(obj: dict) -> Any:
    if obj.get("__ndarray__"):
        return np.frombuffer(obj["data"], dtype=np.dtype(obj["dtype"])).reshape(obj["shape"]).copy()
    if obj.get("__npgeneric__"):
        return np.dtype(obj["dtype"]).type(obj["data"])
    return obj


def packb(obj: Any) -> bytes:
    """``obj`` (dicts, lists, numbers, strings, NumPy arrays and scalars) as msgpack bytes."""
    return msgpack.packb(obj, default=_encode, use_bin_type=True)


#: the most items in one msgpack array or map, and in all of a frame's arrays and maps
#: together: NumPy arrays travel as bytes, so a frame never needs more, and decoding a
#: frame of many small items into Python objects cannot grow it by the ~8x it otherwise
#: does (a 15.5 MiB frame of 250 lists of 65,000 zeros decoded to a 126 MiB peak)
MAX_ITEMS = 65_536
MAX_TOTAL_ITEMS = 262_144


def unpackb(data: bytes) -> Any:
    """What :func:`packb` packed (ValueError for bytes that are not msgpack, or with an
    array or map of more than ``MAX_ITEMS`` items, or more than ``MAX_TOTAL_ITEMS`` in all)."""
    seen = [0]

    def count(n: int) -> None:
        seen[0] += n
        if seen[0] > MAX_TOTAL_ITEMS:
            raise ValueError(f"more than {MAX_TOTAL_ITEMS} list and map items in one message")

    def on_list(items: list) -> list:
        count(len(items))
        return items

    def on_map(obj: dict) -> Any:
        count(len(obj))
        return _decode(obj)

    try:
        return msgpack.unpackb(data, object_hook=on_map, list_hook=on_list, raw=False, max_array_len=MAX_ITEMS,
                               max_map_len=MAX_ITEMS)
    except (msgpack.UnpackException, ValueError, TypeError) as exc:
        raise ValueError(f"not a msgpack message ({type(exc).__name__}: {exc})") from exc
