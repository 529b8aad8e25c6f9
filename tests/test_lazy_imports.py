"""Start-up cost: ``import adgt`` and ``adgt COMMAND`` import only what they use.

``adgt/__init__`` re-exports its names lazily (module ``__getattr__``) and the command line
builds only the parser of the command it runs; these tests check that nothing public changed
(every documented name, the submodules as attributes, the functions ``adgt.simulate`` and
``adgt.sensitivity`` beside their modules, every command's options) and that the
heavy dependencies stay out of the processes that do not need them.
"""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest

import adgt
from adgt import cli

ROOT = Path(__file__).resolve().parents[1]


def _modules_after(code: str) -> set[str]:
    script = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    return set(json.loads(out.stdout.strip().splitlines()[-1]))


def test_import_adgt_loads_no_heavy_dependency():
    loaded = _modules_after("import adgt")
    assert not loaded & {"scipy", "networkx", "numba", "yaml", "adgt.shapley"}


def test_every_exported_name_is_its_modules_object():
    for name in adgt.__all__:
        module = adgt._MODULE_OF.get(name, "errors")
        assert getattr(adgt, name) is getattr(sys.modules[f"adgt.{module}"], name), name
    assert set(adgt._MODULE_OF) <= set(adgt.__all__) <= set(dir(adgt))


@pytest.mark.slow
def test_importing_the_modules_keeps_the_functions():
    code = ("import adgt\nfrom adgt.sensitivities import with_weight\nimport adgt.simulation\n"
            "print(callable(adgt.sensitivity), callable(adgt.simulate), "
            "adgt.sensitivity.__module__, adgt.simulate.__module__, "
            "type(adgt.bounds).__name__, type(adgt).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout.split()
    assert out == ["True", "True", "adgt.sensitivities", "adgt.simulation", "module", "module"]


def test_unknown_attribute_raises_attribute_error():
    with pytest.raises(AttributeError, match="no_such_name"):
        adgt.no_such_name  # noqa: B018


def _help(argv: list[str], parser) -> str:
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), pytest.raises(SystemExit):
        parser.parse_args(argv)
    return buf.getvalue()


@pytest.mark.parametrize("command", sorted(cli._COMMANDS))
def test_one_command_parser_is_the_full_parsers_part(command):
    full = cli.build_parser()
    one = cli._build_parser({command: cli._COMMANDS[command]})
    assert _help([command, "--help"], one) == _help([command, "--help"], full)
    argv = {"study": [command, "x", "--out", "o"], "random": [command],
            "import": [command, "f", "--format", "gml", "--weights", "w", "--goal", "g",
                       "--start", "s"],
            "draw": [command, "m", "--out", "o.png"], "report": [command, "m", "--out", "o"],
            "export": [command, "m", "--format", "json"],
            "simulate": [command, "m", "--seed", "1"]}.get(command, [command, "m"])
    assert vars(one.parse_args(argv)) == vars(full.parse_args(argv))


@pytest.mark.slow
def test_solve_imports_no_module_of_other_commands(tmp_path):
    model = ROOT / "models" / "two-branches.yaml"
    loaded = _modules_after("import contextlib, io\nfrom adgt import cli\n"
                            "with contextlib.redirect_stdout(io.StringIO()):\n"
                            f"    assert cli.main(['solve', {str(model)!r}]) == 0")
    assert not loaded & {"adgt.plots", "adgt.export", "adgt.explorer", "adgt.convert",
                         "adgt.studies", "adgt.sensitivities", "adgt.simulation", "adgt.generators",
                         "matplotlib", "cvxpy"}
    assert "adgt.evaluation" in loaded  # the equilibrium check ran
