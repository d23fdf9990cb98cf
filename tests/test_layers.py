"""The import contracts of ``[tool.tfp-bench.layers]`` hold, and the checker catches each
kind of violation (it is run on a copy of the tree with one planted)."""

from __future__ import annotations

import shutil

import pytest

from tests.layer_check import ROOT, load_config, problems, read_graph


def test_the_layers_hold_with_no_cycles():
    found = problems(read_graph(), load_config())
    assert not found, "\n".join(found)


def test_every_library_module_is_in_a_layer():
    g = read_graph()
    order = load_config()["order"]
    outside = [m for m in g.modules if not any(m == layer or m.startswith(layer + ".") for layer in order)]
    assert sorted(outside) == ["tfp_bench", "tfp_bench.agent"]  # the package face and the deprecated spelling


@pytest.mark.parametrize(("where", "line", "expected"), [
    ("envs/registry.py", "from tfp_bench.harness.executor import ExecutorConfig", "from the layer above"),
    ("tfp_bench/core/stats.py", "from tfp_bench.core.io import canonical_json", "import cycle"),
    ("tfp_bench/board/compare.py", "from tfp_bench.board.schema import _is_int", "private name _is_int"),
    ("tfp_bench/harness/results.py", "def f():\n    from tfp_bench.core.stats import wilson_interval",
     "inside a function"),
    ("tfp_bench/pipeline/spec.py", "from tfp_bench.cli.common import app", "imports the command line"),
])
def test_the_checker_catches_a_planted_violation(tmp_path, where, line, expected):
    tree = tmp_path / "tree"
    for part in ("tfp_bench", "envs", "agents"):
        shutil.copytree(ROOT / part, tree / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tree / "pyproject.toml")
    if "cycle" in expected:  # io imports stats back
        (tree / "tfp_bench/core/io.py").write_text((tree / "tfp_bench/core/io.py").read_text()
                                                   + "\nfrom tfp_bench.core.stats import wilson_interval\n")
    target = tree / where
    target.write_text(target.read_text() + "\n" + line + "\n")
    import tests.layer_check as lc

    found = problems(lc.read_graph(tree), lc.load_config(tree))
    assert any(expected in p for p in found), found
