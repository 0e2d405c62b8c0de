"""The code's shape, drawn from its syntax trees: no function of the package, the scene code or
the scripts runs past 80 lines or takes more than 8 parameters (positional and keyword, `*args`
and `**kwargs` one each, `self`/`cls` not counted). A group of values that travels together is
one small dataclass; a long function is a few named steps."""

import ast
import functools
from pathlib import Path

from tests.helpers import REPO

MAX_LINES = 80
MAX_PARAMETERS = 8
ROOTS = ("stereo_lightning", "blender", "scripts")

# Each exception, by "path::qualified name", with the limit it may pass. The LightningCLI
# `__init__`s of the LightningModules and DataModules are the config schema: their parameters
# are the YAML keys.
ALLOWED = {
    "stereo_lightning/data/datamodules.py::BaseDataModule.__init__": "parameters",
    "stereo_lightning/tasks/keypoint.py::KeypointTask.__init__": "parameters",
    "stereo_lightning/tasks/pose.py::PoseRegressionTask.__init__": "parameters",
    "stereo_lightning/tasks/pose.py::PoseSequenceRegressionTask.__init__": "parameters",
    "stereo_lightning/tasks/regression.py::SequenceRegressionTask.__init__": "parameters",
}


def parameters(arguments: ast.arguments) -> int:
    positional = [a.arg for a in arguments.posonlyargs + arguments.args]
    count = len(positional) + len(arguments.kwonlyargs)
    count += (arguments.vararg is not None) + (arguments.kwarg is not None)
    return count - (positional[:1] in (["self"], ["cls"]))


def functions(tree: ast.AST, prefix: str = ""):
    """Every function below `tree`, nested ones too, with its qualified name."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            yield prefix + node.name, node
            yield from functions(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.ClassDef):
            yield from functions(node, f"{prefix}{node.name}.")
        else:
            yield from functions(node, prefix)


@functools.cache
def over_the_limits() -> dict[str, set[str]]:
    """Each function past a limit, by "path::qualified name", with the limits it passes."""
    found: dict[str, set[str]] = {}
    for root in ROOTS:
        for path in sorted((REPO / root).rglob("*.py")):
            tree = ast.parse(path.read_text(), filename=str(path))
            for name, node in functions(tree):
                passed = set()
                if node.end_lineno - node.lineno + 1 > MAX_LINES:
                    passed.add("lines")
                if parameters(node.args) > MAX_PARAMETERS:
                    passed.add("parameters")
                if passed:
                    found[f"{path.relative_to(REPO).as_posix()}::{name}"] = passed
    return found


def test_the_parameters_are_counted_as_stated():
    (plain,) = ast.parse("def f(self, a, /, b, *c, d, **e): pass").body
    assert parameters(plain.args) == 5


def test_no_function_is_over_80_lines_or_8_parameters():
    offenders = [
        f"{name}: {', '.join(sorted(passed))}"
        for name, passed in over_the_limits().items()
        if passed - {ALLOWED.get(name)}
    ]
    assert not offenders, "over the limits:\n" + "\n".join(offenders)


def test_every_exception_is_still_needed():
    """An exception whose function has come within the limits, or gone, leaves the list."""
    found = over_the_limits()
    stale = [name for name, limit in ALLOWED.items() if limit not in found.get(name, set())]
    assert not stale, "within the limits now, so off the list:\n" + "\n".join(stale)


def test_the_roots_exist():
    assert all(Path(REPO / root).is_dir() for root in ROOTS)
