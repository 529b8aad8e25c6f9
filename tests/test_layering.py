"""The package's layering: a module only imports modules of the layers below it.

``LAYERS`` declares the layers, lowest first; ``docs/api.md`` draws the same layers (the test
reads its diagram back). Two checks:

* importing the modules one by one in layer order (in a fresh interpreter, with the package's
  ``__init__`` left out so that it does not import everything first) never loads a module that
  has not been imported yet: the top-level imports only go down;
* parsing every module with :mod:`ast`, every ``adgt`` import, top-level or lazy (inside a
  function), goes to a lower layer, except the lazy ones listed in ``LAZY_UPWARD`` with the
  reason each is allowed.

A new module (or subpackage module, dotted: ``matrix_games.simplex``) must be added to
``LAYERS`` and to the diagram in ``docs/api.md``.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "adgt"
API = ROOT / "docs" / "api.md"

#: Lowest layer first. A module may import the modules of the layers below its own.
LAYERS: list[list[str]] = [
    ["_jit"],                                             # kernels compiled or as Python
    ["errors", "_values", "summary", "_certify_kernels", "_segments",  # no adgt imports but _jit
     "_evaluation_kernels", "_state_space_kernels", "matrix_games._kernels",
     "matrix_games.solution"],
    ["model"],                                            # the validated scenario
    ["scenario", "convert", "generators", "state_space"],  # models in and out; the joint graph
    ["bounds", "resources",                              # bounds, sizes
     "matrix_games.exact", "matrix_games.lp", "matrix_games.support"],  # stage-game backends
    ["matrix_games.block", "policy", "stage_games"],      # block driver; strategies; Q
    ["matrix_games", "result", "_markov", "_brackets"],   # backends' API; result; chains; gaps
    ["best_response", "simulation"],                      # best responses; strategies played
    ["certify"],                                          # certificates (widening: MDPs)
    ["polish"],                                           # strategy iteration on the bracket
    ["shapley"],                                          # the solver
    ["evaluation", "bayes.misspecification"],             # strategies evaluated; assumed ammo
    ["bayes.public_game", "bayes.lp"],                    # public states; LPs and backends
    ["bayes.bounds"],                                     # bounds over the belief simplex
    ["bayes.backup"],                                     # point-based backups (LPs)
    ["bayes.controller"],                                 # blue's finite controller
    ["bayes.result"],                                     # the typed game's result
    ["bayes.solver", "bayes.play"],                       # the search; sampled play
    ["bayes"],                                            # the typed game's API
    ["sensitivities", "tables"],                          # derivatives of the value; state tables
    ["plots", "export"],                                  # figures and exchange formats
    ["studies.spec", "studies.table"],                    # study files; study tables
    ["studies.cases", "studies.claims"],                  # cases of a study; the paper's claims
    ["studies.figures"],                                  # study figures
    ["studies.run"],                                      # running a study
    ["display", "explorer", "studies"],                   # notebooks, the HTML explorer, studies
    ["cli", "__init__"],                                  # entry points
]

#: Lazy imports (inside a function) of a higher layer, each with the reason it is allowed.
LAZY_UPWARD: dict[tuple[str, str], str] = {
    ("shapley", "bayes"): "solve: a model with red.types (blue does not know red's ammo) is "
                          "handed to adgt.bayes.solve_typed, a one-line delegation",
    ("model", "display"): "Model._repr_html_: the Jupyter view draws with plots",
    ("result", "display"): "SolveResult._repr_html_: the Jupyter view",
    ("result", "explorer"): "SolveResult.to_html: a thin wrapper of explorer.write_html",
    ("bayes.result", "explorer"): "BayesResult.to_html: a thin wrapper of explorer.write_html",
    ("result", "tables"): "SolveResult.to_frame: a thin wrapper of tables.to_frame",
}

#: Names imported from the package itself that are attributes, not modules.
PACKAGE_ATTRIBUTES = {"__version__"}


def module_names() -> list[str]:
    """Every module of the package, dotted below ``adgt`` (``__init__`` for the package)."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE).with_suffix("").parts)
        if parts[-1] == "__init__" and len(parts) > 1:
            parts = parts[:-1]
        names.append(".".join(parts))
    return names


def layer_of() -> dict[str, int]:
    return {name: i for i, layer in enumerate(LAYERS) for name in layer}


def _is_module(name: str) -> bool:
    path = PACKAGE.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def imports(name: str) -> list[tuple[str, bool, int]]:
    """``(imported module, lazy, line)`` for every adgt import of module ``name``."""
    parts = name.split(".")
    is_package = name == "__init__" or (PACKAGE.joinpath(*parts) / "__init__.py").is_file()
    path = PACKAGE / "__init__.py" if name == "__init__" else (
        PACKAGE.joinpath(*parts, "__init__.py") if is_package
        else PACKAGE.joinpath(*parts).with_suffix(".py"))
    here = [] if name == "__init__" else (parts if is_package else parts[:-1])
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found: list[tuple[str, bool, int]] = []

    def add(target: list[str], lazy: bool, line: int) -> None:
        item = (".".join(target) or "__init__", lazy, line)
        if item not in found:
            found.append(item)

    def visit(node: ast.AST, lazy: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue  # annotations only, never run
            if isinstance(child, ast.ImportFrom):
                module = (child.module or "").split(".") if child.module else []
                if child.level:  # relative: from .x import y, from .. import z
                    _from(here[:len(here) - child.level + 1] + module, child, lazy)
                elif module[:1] == ["adgt"]:
                    _from(module[1:], child, lazy)
            elif isinstance(child, ast.Import):
                for alias in child.names:
                    if alias.name.split(".")[0] == "adgt":
                        add(alias.name.split(".")[1:], lazy, child.lineno)
            visit(child, lazy or isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef
                                            | ast.Lambda))

    def _from(target: list[str], node: ast.ImportFrom, lazy: bool) -> None:
        for alias in node.names:
            sub = ".".join([*target, alias.name])
            if _is_module(sub):  # from . import model: the module itself
                add(sub.split("."), lazy, node.lineno)
            elif target or alias.name not in PACKAGE_ATTRIBUTES:
                add(target, lazy, node.lineno)

    visit(tree, False)
    return found


def test_every_module_has_a_layer():
    declared = [name for layer in LAYERS for name in layer]
    assert len(declared) == len(set(declared)), "a module is declared twice in LAYERS"
    missing = sorted(set(module_names()) - set(declared))
    assert not missing, f"add {missing} to LAYERS in tests/test_layering.py and to docs/api.md"
    gone = sorted(set(declared) - set(module_names()))
    assert not gone, f"LAYERS names modules that do not exist: {gone}"


def test_no_module_imports_a_higher_layer():
    layer = layer_of()
    bad = []
    used = set()
    for name in module_names():
        for target, lazy, line in imports(name):
            if target == name or target not in layer or layer[target] < layer[name]:
                continue
            if lazy and (name, target) in LAZY_UPWARD:
                used.add((name, target))
                continue
            kind = "lazy import" if lazy else "import"
            bad.append(f"adgt/{name}: line {line}: {kind} of {target} (layer {layer[target]}) "
                       f"from layer {layer[name]}")
    assert not bad, "upward imports:\n" + "\n".join(bad)
    stale = sorted(set(LAZY_UPWARD) - used)
    assert not stale, f"LAZY_UPWARD lists imports that no longer exist: {stale}"


@pytest.mark.slow
def test_importing_in_layer_order_loads_nothing_above():
    order = [name for layer in LAYERS for name in layer if name != "__init__"]
    # a stand-in package: importing adgt.x must not run adgt/__init__ (it imports everything);
    # likewise for a subpackage until the subpackage itself comes in the order
    script = f"""
import importlib, json, sys, types
pkg = types.ModuleType("adgt")
pkg.__path__ = [{str(PACKAGE)!r}]
pkg.__version__ = "layering-test"
sys.modules["adgt"] = pkg
report = {{}}
for name in {order!r}:
    parent = name.rpartition(".")[0]
    if parent and "adgt." + parent not in sys.modules:
        sub = types.ModuleType("adgt." + parent)
        sub.__path__ = [{str(PACKAGE)!r} + "/" + parent.replace(".", "/")]
        sub.__stand_in__ = True
        sys.modules["adgt." + parent] = sub
    if getattr(sys.modules.get("adgt." + name), "__stand_in__", False):
        del sys.modules["adgt." + name]  # now the real subpackage (its __init__)
    before = set(sys.modules)
    importlib.import_module("adgt." + name)
    report[name] = sorted(m[5:] for m in set(sys.modules) - before
                          if m.startswith("adgt.") and m != "adgt." + name)
print(json.dumps(report))
"""
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    early = {name: extra for name, extra in loaded.items() if extra}
    assert not early, f"importing these modules loaded modules not imported yet: {early}"


def diagram_layers() -> list[list[str]]:
    """The layers drawn in docs/api.md, lowest first."""
    text = API.read_text(encoding="utf-8")
    block = re.search(r"<!-- layers -->\n+```text\n(.*?)```", text, re.S)
    assert block, "docs/api.md: the layering diagram (```text after <!-- layers -->) is missing"
    rows, pending = [], ""
    for line in block.group(1).splitlines():
        line = line.strip()
        if not line or set(line) <= set("│▲ "):
            continue
        names = pending + re.split(r"\s{2,}", line)[0]
        if names.rstrip().endswith("·"):  # a long row continues on the next line
            pending = names.rstrip() + " "
            continue
        pending = ""
        rows.append([n.strip() for n in names.split("·")])
    return rows[::-1]


def test_best_responses_below_the_solver_and_its_checks_above():
    """Chains and linear solves under the best responses, which the solver's polish uses;
    the evaluation of strategies and the equilibrium check of a solve above the solver."""
    layer = layer_of()
    order = ["_markov", "best_response", "polish", "shapley", "evaluation"]
    assert [layer[m] for m in order] == sorted({layer[m] for m in order}), order
    assert layer["_brackets"] < layer["polish"] and layer["result"] < layer["polish"]


def test_the_docs_diagram_matches_the_layers():
    drawn = [[("__init__" if n == "adgt" else n) for n in row] for row in diagram_layers()]
    assert [sorted(r) for r in drawn] == [sorted(r) for r in LAYERS]


@pytest.mark.parametrize("pair", sorted(LAZY_UPWARD))
def test_allowed_lazy_imports_have_a_reason(pair):
    assert len(LAZY_UPWARD[pair]) > 20
