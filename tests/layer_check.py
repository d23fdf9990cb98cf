"""A layer checker for tfp-bench's import structure, driven by ``[tool.tfp-bench.layers]``
in pyproject.toml (import-linter cannot be used here: it finds a package's modules under its
own folder, and ``tfp_bench.envs`` and ``tfp_bench.agents`` live in ``envs/`` and ``agents/``).

It reads every module of the distribution (the package folders of
``[tool.setuptools.package-dir]``) with ``ast`` -- nothing is imported -- and reports:

- an import from a layer to a layer above it (``order`` lists them top to bottom);
- a cycle of modules importing each other (at any level: a function-level import counts);
- an import of another module's underscore name;
- a project import inside a function (allowed only for the optional or heavy modules
  that ``deferred`` names, and the project modules that import them);
- a library module that imports ``tfp_bench.cli``.
"""

from __future__ import annotations

import ast
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Import:
    """One import statement's edge: ``source`` imports ``target`` (a project module),
    taking ``names`` from it, at ``line``, ``deferred`` when inside a function."""

    source: str
    target: str
    names: tuple[str, ...]
    line: int
    deferred: bool


@dataclass
class Graph:
    root: Path = ROOT
    modules: dict[str, Path] = field(default_factory=dict)
    imports: list[Import] = field(default_factory=list)


def package_dirs(root: Path = ROOT) -> dict[str, Path]:
    """Package name -> its folder, from pyproject's setuptools section."""
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    mapping = cfg.get("package-dir", {})
    out = {}
    for pkg in cfg["packages"]:
        # the nearest mapped ancestor decides the folder
        parts = pkg.split(".")
        for i in range(len(parts), 0, -1):
            head = ".".join(parts[:i])
            if head in mapping:
                out[pkg] = root / mapping[head] / Path(*parts[i:])
                break
        else:
            out[pkg] = root / Path(*parts)
    return out


def read_graph(root: Path = ROOT) -> Graph:
    g = Graph(root)
    dirs = package_dirs(root)
    for pkg, folder in dirs.items():
        for path in sorted(folder.glob("*.py")):
            name = pkg if path.stem == "__init__" else f"{pkg}.{path.stem}"
            g.modules[name] = path
    for name, path in g.modules.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        package = name if path.stem == "__init__" else name.rpartition(".")[0]
        in_function = _function_nodes(tree)
        for node in ast.walk(tree):
            if not isinstance(node, (ast.Import, ast.ImportFrom)):
                continue
            for target, names in _targets(node, package, g.modules):
                g.imports.append(Import(name, target, names, node.lineno, id(node) in in_function))
    return g


def _function_nodes(tree: ast.AST) -> set[int]:
    out: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            out.update(id(n) for n in ast.walk(fn) if n is not fn)
    return out


def _longest_module(dotted: str, modules: dict[str, Path]) -> str | None:
    while dotted:
        if dotted in modules:
            return dotted
        dotted = dotted.rpartition(".")[0]
    return None


def _targets(node: ast.Import | ast.ImportFrom, package: str, modules: dict[str, Path]):
    if isinstance(node, ast.Import):
        for alias in node.names:
            target = _longest_module(alias.name, modules)
            if target:
                yield target, ()
        return
    if node.level:
        base = package.split(".")
        base = base[: len(base) - (node.level - 1)]
        module = ".".join(base + ([node.module] if node.module else []))
    else:
        module = node.module or ""
    if not module.startswith("tfp_bench"):
        return
    for alias in node.names:
        sub = f"{module}.{alias.name}"
        if sub in modules:  # ``from pkg import module``
            yield sub, ()
        else:
            target = _longest_module(module, modules)
            if target:
                yield target, (alias.name,)


def layer_of(module: str, order: list[str]) -> int | None:
    """The index of the layer ``module`` belongs to (0 = top), None outside every layer."""
    for i, layer in enumerate(order):
        if module == layer or module.startswith(layer + "."):
            return i
    return None


def cycles(g: Graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    edges: dict[str, set[str]] = {m: set() for m in g.modules}
    for imp in g.imports:
        if imp.target != imp.source and not _is_ancestor_package(imp.target, imp.source):
            edges[imp.source].add(imp.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(edges[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def _is_ancestor_package(target: str, source: str) -> bool:
    # importing ``tfp_bench.envs.perturbation`` runs ``tfp_bench/__init__`` first: that
    # is Python's package machinery, not an import the module makes
    return source.startswith(target + ".") and target.count(".") == 0


def problems(g: Graph, config: dict) -> list[str]:
    """Every violation of the contracts in ``config`` (``[tool.tfp-bench.layers]``)."""
    order: list[str] = config["order"]
    deferred_ok = tuple(config.get("deferred", ()))
    out = []
    for imp in g.imports:
        src, dst = layer_of(imp.source, order), layer_of(imp.target, order)
        where = f"{g.modules[imp.source].relative_to(g.root)}:{imp.line}"
        if src is not None and dst is not None and dst < src:
            out.append(f"{where}: {imp.source} (layer {order[src]}) imports {imp.target} from the layer above, "
                       f"{order[dst]}")
        if src is not None and dst is None and imp.target != "tfp_bench":
            out.append(f"{where}: {imp.source} imports {imp.target}, which is in no layer")
        if imp.target.startswith("tfp_bench.cli") and not imp.source.startswith("tfp_bench.cli"):
            out.append(f"{where}: the library module {imp.source} imports the command line ({imp.target})")
        for n in imp.names:
            if n.startswith("_") and not n.startswith("__") and imp.target != imp.source:
                out.append(f"{where}: {imp.source} imports {imp.target}'s private name {n}")
        if imp.deferred and not imp.target.startswith(deferred_ok):
            out.append(f"{where}: {imp.source} imports {imp.target} inside a function (allowed only for the "
                       f"optional modules of [tool.tfp-bench.layers] deferred)")
    for comp in cycles(g):
        out.append("import cycle: " + " -> ".join(comp))
    return out


def load_config(root: Path = ROOT) -> dict:
    return tomllib.loads((root / "pyproject.toml").read_text())["tool"]["tfp-bench"]["layers"]
