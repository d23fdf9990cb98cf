"""Spaces and encodings shared by every tfp-bench env: the ``instruction`` entry of the
observation (``instruction=`` "text", "tokens" or "none"), the numeric form of ``info``
(``info=`` "readable" or "numeric"), and validation of a single action against a 1-D Box.

The instruction is the task's language string and nothing else: it is fixed for an
episode and states the task (for CountingPickPlace, N), never progress. Its three forms
carry the same content, so a choice of form never changes what an agent can know.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector.utils import shared_memory as _shared_memory

from tfp_bench.core.failures import FAILURE_TAGS

INSTRUCTION_CHARSET: str = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 ,.'-"
INSTRUCTION_MAX_LEN: int = 128   # LIBERO's longest (86 characters) with the language perturbation's prefix and suffix

#: the forms of the ``instruction`` observation entry (make kwarg ``instruction=``):
#: ``text`` a ``gymnasium.spaces.Text`` string (default); ``tokens`` the same string as
#: word ids (``encode_instruction``) in a fixed-length integer Box, for clients without
#: Text support (flatteners, Stable-Baselines3's checker); ``none`` no instruction entry.
INSTRUCTION_MODES: tuple[str, ...] = ("text", "tokens", "none")

#: the words of every task's instructions. Word ``INSTRUCTION_VOCAB[i]`` has token id
#: ``i + 1``; id 0 pads. Append-only, so an id never changes meaning; a new task appends
#: the words it uses (``encode_instruction`` names a missing one).
INSTRUCTION_VOCAB: tuple[str, ...] = (
    # TFP/ObjectSwap-v0: "swap the red block and the blue block"
    "swap", "the", "red", "block", "and", "blue",
    # TFP/CountingPickPlace-v0: "put {one block, two blocks, three blocks} into the bin"
    "put", "one", "two", "three", "blocks", "into", "bin",
    # TFP/ShellGameTouch-v0: "touch the mug that hides the red ball"
    "touch", "mug", "that", "hides", "ball",
    # TFP/OccludedIntercept-v0: "tap the mark when the puck is under it"
    "tap", "mark", "when", "puck", "is", "under", "it",
    # the LIBERO suites (TFP/LIBERO-*-v0): the words of their 40 task instructions
    "pick", "up", "black", "bowl", "between", "plate", "ramekin", "place", "on", "next", "to", "from",
    "table", "center", "cookie", "box", "in", "top", "drawer", "of", "wooden", "cabinet", "stove", "alphabet",
    "soup", "basket", "cream", "cheese", "salad", "dressing", "bbq", "sauce", "ketchup", "tomato", "butter", "milk",
    "chocolate", "pudding", "orange", "juice", "open", "middle", "wine", "bottle", "inside", "push", "front", "turn",
    "rack", "both", "moka", "pot", "bottom", "close", "white", "left", "yellow", "right", "book", "back",
    "compartment", "caddy", "pots", "microwave",
    # the language perturbation's paraphrases (envs/perturbation/language.py)
    "grab", "lift", "take", "set", "move", "exchange", "switch", "press", "start", "pull", "shut", "closed", "cube",
    "cubes", "brick", "bricks", "container", "dish", "hamper", "marker", "target", "disc", "onto", "below",
    "beneath", "beside", "at", "moment", "each", "four", "five", "six", "seven", "eight", "nine", "ten", "please",
    "now", "could", "you", "go", "ahead", "for", "me", "carefully", "away",
)
INSTRUCTION_TOKENS: int = 32   # length of the token form (longest: LIBERO's 19 words, + 7 of a paraphrase)
PAD_TOKEN: int = 0

#: the forms of ``info`` (make kwarg ``info=``): ``readable`` (default) keeps strings,
#: lists, dicts and None; ``numeric`` makes every value a number or a fixed-shape numeric
#: array, which batched wrappers can stack (TorchRL's ``GymEnv(..., num_envs=N)``
#: reads every info key and takes no strings, lists, dicts or None).
INFO_MODES: tuple[str, ...] = ("readable", "numeric")
#: ``info["failure_tag"]`` in the numeric form: the tag's index in ``FAILURE_TAGS``, or
#: this code on success (the readable form's None).
NO_FAILURE: int = -1


class InstructionText(spaces.Text):
    """The ``gymnasium.spaces.Text`` of the instruction, also correct through shared memory.

    Gymnasium 1.4's ``AsyncVectorEnv`` (``shared_memory=True``, its default, also behind
    ``gym.make_vec(..., vectorization_mode="async")`` and TorchRL's ``GymEnv(...,
    num_envs=N)``) reads a Text entry from shared memory once, when the vector env is
    built, and returns that stale tuple ever after (strings of 'a', the character of code
    0). For this space the read returns :class:`SharedTextBatch`, which decodes the
    buffer whenever it is read, so the batch holds the instructions the workers wrote.
    Everything else is ``spaces.Text``'s.
    """


class SharedTextBatch(Sequence):
    """A batch of strings decoded from a vector env's shared buffer at each access.

    A copy (``copy.copy``, ``copy.deepcopy``: what ``AsyncVectorEnv(copy=True)``, the
    default, hands back) is a plain tuple of the strings at that moment.
    """

    def __init__(self, space: spaces.Text, buffer: Any, n: int) -> None:
        self._space, self._buffer, self._n = space, buffer, n

    def _decode(self) -> tuple[str, ...]:
        return _read_text(self._space, self._buffer, self._n)

    def __getitem__(self, index):
        return self._decode()[index]

    def __len__(self) -> int:
        return self._n

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Sequence) and not isinstance(other, str) and self._decode() == tuple(other)

    __hash__ = None  # mutable: it follows the buffer

    def __copy__(self) -> tuple[str, ...]:
        return self._decode()

    def __deepcopy__(self, memo: dict) -> tuple[str, ...]:
        return self._decode()

    def __repr__(self) -> str:
        return f"SharedTextBatch({self._decode()!r})"


_read_text = _shared_memory.read_from_shared_memory.dispatch(spaces.Text)


@_shared_memory.read_from_shared_memory.register(InstructionText)
def _read_instruction_batch(space: InstructionText, shared_memory: Any, n: int = 1) -> SharedTextBatch:
    return SharedTextBatch(space, shared_memory, n)


def instruction_space() -> spaces.Text:
    """The ``instruction`` entry in its default form: a natural-language task string."""
    return InstructionText(max_length=INSTRUCTION_MAX_LEN, min_length=1, charset=INSTRUCTION_CHARSET)


def check_choice(name: str, value: Any, valid: tuple[str, ...]) -> str:
    """``value`` if it is one of ``valid``, else a ValueError naming ``name`` and the choices."""
    if not (isinstance(value, str) and value in valid):
        raise ValueError(f"unknown {name} {value!r}; valid: {', '.join(repr(v) for v in valid)}")
    return value


def instruction_entry_space(mode: str) -> spaces.Space | None:
    """The observation space of the ``instruction`` entry in form ``mode`` (None: no entry)."""
    check_choice("instruction", mode, INSTRUCTION_MODES)
    if mode == "text":
        return instruction_space()
    if mode == "tokens":
        return spaces.Box(PAD_TOKEN, len(INSTRUCTION_VOCAB), shape=(INSTRUCTION_TOKENS,), dtype=np.int64)
    return None


def instruction_words(text: str) -> list[str]:
    """The words of an instruction: lower-cased runs of letters, digits and apostrophes
    (punctuation and hyphens separate words and are dropped)."""
    return re.findall(r"[a-z0-9']+", text.lower())


def encode_instruction(text: str) -> np.ndarray:
    """(INSTRUCTION_TOKENS,) int64 token ids of ``text`` (word ``w`` is
    ``INSTRUCTION_VOCAB.index(w) + 1``), padded with ``PAD_TOKEN`` (0).

    Example:
        >>> encode_instruction("swap the red block and the blue block")[:9].tolist()
        [1, 2, 3, 4, 5, 2, 6, 4, 0]
    """
    words = instruction_words(text)
    missing = [w for w in words if w not in INSTRUCTION_VOCAB]
    if missing:
        raise ValueError(f"instruction {text!r} has words {missing} that are not in INSTRUCTION_VOCAB "
                         f"(envs/spaces.py); append them there")
    if len(words) > INSTRUCTION_TOKENS:
        raise ValueError(f"instruction {text!r} has {len(words)} words; the token form holds at most "
                         f"INSTRUCTION_TOKENS={INSTRUCTION_TOKENS}")
    out = np.full(INSTRUCTION_TOKENS, PAD_TOKEN, dtype=np.int64)
    out[: len(words)] = [INSTRUCTION_VOCAB.index(w) + 1 for w in words]
    return out


def decode_instruction(tokens: Any) -> str:
    """The words of a token form, joined by spaces (padding dropped); the inverse of
    :func:`encode_instruction` for instructions of lower-case words."""
    ids = np.asarray(tokens).reshape(-1)
    bad = [int(t) for t in ids if not 0 <= int(t) <= len(INSTRUCTION_VOCAB)]
    if bad:
        raise ValueError(f"token ids must be in [0, {len(INSTRUCTION_VOCAB)}], got {bad}")
    return " ".join(INSTRUCTION_VOCAB[int(t) - 1] for t in ids if int(t) != PAD_TOKEN)


def instruction_entry(mode: str, text: str) -> Any:
    """The ``instruction`` observation value of ``text`` in form ``mode`` ("none": None)."""
    if mode == "text":
        return text
    if mode == "tokens":
        return encode_instruction(text)
    return None


# ---------------------------------------------------------------- numeric info
def failure_code(tag: str | None) -> int:
    """The numeric form of a failure tag: its index in ``FAILURE_TAGS``, ``NO_FAILURE`` for None."""
    if tag is None:
        return NO_FAILURE
    if tag not in FAILURE_TAGS:
        raise ValueError(f"unknown failure tag {tag!r}; valid: None, {', '.join(FAILURE_TAGS)}")
    return FAILURE_TAGS.index(tag)


def failure_tag_name(value: Any) -> str | None:
    """A failure tag from either form of ``info["failure_tag"]``: a tag or None (readable)
    passes through; a code (numeric, also a NumPy scalar or a 0-d array) is decoded.

    Example:
        >>> failure_tag_name(2), failure_tag_name(-1), failure_tag_name("Exec")
        ('Target', None, 'Exec')
    """
    if value is None or isinstance(value, str):
        return None if value is None else FAILURE_TAGS[failure_code(value)]
    code = np.asarray(value).reshape(-1)
    if code.size != 1 or code.dtype.kind not in "iu" or not NO_FAILURE <= int(code[0]) < len(FAILURE_TAGS):
        raise ValueError(f"a failure code is an integer in [{NO_FAILURE}, {len(FAILURE_TAGS) - 1}], got {value!r}")
    return None if int(code[0]) == NO_FAILURE else FAILURE_TAGS[int(code[0])]


def encode_events(events: Sequence[str], names: tuple[str, ...]) -> np.ndarray:
    """(len(names),) bool: which of the task's events happened at this step."""
    unknown = [e for e in events if e not in names]
    if unknown:
        raise ValueError(f"events {unknown} are not in the task's event_names {names}")
    return np.array([n in events for n in names], dtype=bool)


def decode_events(flags: Any, names: tuple[str, ...]) -> list[str]:
    """The names of the events flagged in a numeric ``info["events"]``, in ``names`` order."""
    flags = np.asarray(flags, dtype=bool).reshape(-1)
    if flags.shape != (len(names),):
        raise ValueError(f"events flags must have shape ({len(names)},), got {flags.shape}")
    return [n for n, f in zip(names, flags) if f]


def check_numeric_info(info: dict[str, Any], env_name: str) -> dict[str, Any]:
    """``info`` with every value a numeric NumPy array or scalar, else a TypeError naming
    the key (a task that adds an info key must give its numeric form). Python ints and
    floats become ``np.int64`` and ``np.float64``, bools 0-d bool arrays: TorchRL's info
    reader needs a ``dtype``, and Gymnasium's vector envs stack a 0-d array into a bool
    array (an ``np.bool_`` scalar they would stack as objects)."""
    out = {}
    for key, value in info.items():
        if isinstance(value, (bool, np.bool_)):
            value = np.asarray(value, dtype=bool)
        elif isinstance(value, int) and not isinstance(value, np.number):
            value = np.int64(value)
        elif isinstance(value, float):
            value = np.float64(value)
        ok = isinstance(value, np.number | np.bool_) or (isinstance(value, np.ndarray) and value.dtype.kind in "biuf")
        if not ok:
            raise TypeError(f"{env_name}: info[{key!r}] is {type(value).__name__}, which has no numeric "
                            f"form; give it one in the task's numeric info")
        out[key] = value
    return out


def validate_box_action(action: Any, space: spaces.Box) -> np.ndarray:
    """``action`` as float64 of ``space.shape``, clipped to the bounds and rounded to the
    space's dtype (float32), or a ValueError that names the expected shape and bounds and
    what came instead. The rounding makes a step the same whoever sends the action: a NumPy
    script's float64 and a torch policy's float32 move the simulator alike (LIBERO's
    contacts part at float32 rounding within a few dozen steps).

    Example:
        >>> space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        >>> validate_box_action([0.1], space)[0] == np.float32(0.1)
        np.True_
    """
    shape = space.shape
    try:
        arr = np.asarray(action)
    except Exception as exc:  # ragged lists, objects that are not array-like
        raise ValueError(f"action must be array-like of shape {shape} in {space}, "
                         f"got {type(action).__name__}") from exc
    if arr.dtype.kind not in "fiu":
        raise ValueError(f"action must be a real-valued (float or int) array of shape {shape} in "
                         f"{space}, got dtype {arr.dtype}")
    if arr.shape != shape:
        raise ValueError(f"action must have shape {shape} in {space}, got shape {arr.shape}")
    arr = arr.astype(np.float64)
    if not np.isfinite(arr).all():
        raise ValueError(f"action contains NaN or inf at indices {np.flatnonzero(~np.isfinite(arr)).tolist()}; "
                         f"expected finite values in {space}")
    arr = np.clip(arr, space.low, space.high)
    return arr.astype(space.dtype).astype(np.float64) if space.dtype.kind == "f" else arr
