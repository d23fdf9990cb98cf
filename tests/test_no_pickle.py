"""No file the tool reads is unpickled: every load path in the product's code is one of
the safe forms (``torch.load(..., weights_only=True)``, ``load_memmap(...,
allow_pickle=False)``), and none of the unpickling readers appears at all."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CODE = sorted(p for d in ("tfp_bench", "envs", "agents", "scripts", "benchmarks") for p in (REPO / d).rglob("*.py"))
#: callables that unpickle, by their last name; and the keyword each safe form must set
UNPICKLERS = {"pickle.load", "pickle.loads", "read_pickle", "cloudpickle.load", "dill.load", "joblib.load",
              "marshal.load", "shelve.open", "Unpickler"}
SAFE_FORMS = {"torch.load": ("weights_only", True), "load_memmap": ("allow_pickle", False),
              "np.load": ("allow_pickle", False), "numpy.load": ("allow_pickle", False)}


def _name(node: ast.AST) -> str:
    if isinstance(node, ast.Attribute):
        return f"{_name(node.value)}.{node.attr}"
    return node.id if isinstance(node, ast.Name) else ""


def _calls() -> list[tuple[str, int, str, ast.Call]]:
    out = []
    for path in CODE:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Call):
                out.append((str(path.relative_to(REPO)), node.lineno, _name(node.func), node))
    return out


def test_the_scan_sees_the_load_paths_it_must_check():
    names = {name for _, _, name, _ in _calls()}
    assert "torch.load" in names and any(n.endswith("load_memmap") for n in names)


def test_no_load_path_unpickles():
    bad = []
    for where, line, name, call in _calls():
        short = name.split(".")[-1]
        if name in UNPICKLERS or short in {"read_pickle", "Unpickler"}:
            bad.append(f"{where}:{line}: {name}")
        for form, (key, value) in SAFE_FORMS.items():
            if name == form or (form == "load_memmap" and short == "load_memmap"):
                kw = {k.arg: k.value for k in call.keywords}
                if not (key in kw and isinstance(kw[key], ast.Constant) and kw[key].value is value):
                    bad.append(f"{where}:{line}: {name} without {key}={value}")
    assert not bad, bad


@pytest.mark.parametrize("source,caught", [("import pickle\npickle.loads(b'')\n", True),
                                           ("import torch\ntorch.load('x')\n", True),
                                           ("import torch\ntorch.load('x', weights_only=True)\n", False)])
def test_the_check_can_fail(source, caught, tmp_path, monkeypatch):
    f = tmp_path / "m.py"
    f.write_text(source)
    monkeypatch.setattr("tests.test_no_pickle.CODE", [f])
    monkeypatch.setattr("tests.test_no_pickle.REPO", tmp_path)
    if caught:
        with pytest.raises(AssertionError):
            test_no_load_path_unpickles()
    else:
        test_no_load_path_unpickles()
