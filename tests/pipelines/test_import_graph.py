"""The pipelines' import graph, drawn from the code: the jobs are compositions of shared
modules and never import one another, and nothing imports in a circle."""

import ast
from pathlib import Path

import stereo_lightning.pipelines

PACKAGE = "stereo_lightning.pipelines"
FOLDER = Path(stereo_lightning.pipelines.__file__).parent
# A module that is one job's own part, imported by that job alone.
JOB_PARTS = {
    "reproduce_report": "reproduce",
    "robustness_sweeps": "robustness",
    "robustness_steps": "robustness",
    "robustness_report": "robustness",
}


def modules() -> dict[str, ast.Module]:
    return {path.stem: ast.parse(path.read_text()) for path in sorted(FOLDER.glob("*.py"))}


def imported(tree: ast.Module) -> dict[str, bool]:
    """The pipelines modules a module imports, each with whether only a function does."""
    found: dict[str, bool] = {}
    top = set(map(id, tree.body))
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.ImportFrom) and node.module == PACKAGE:
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith(PACKAGE + "."):
            names = [node.module.split(".")[2]]
        elif isinstance(node, ast.Import):
            names = [a.name.split(".")[2] for a in node.names if a.name.startswith(PACKAGE + ".")]
        for name in names:
            found[name] = found.get(name, True) and id(node) not in top
    return found


def graph() -> dict[str, dict[str, bool]]:
    trees = modules()
    return {name: {m: f for m, f in imported(tree).items() if m in trees}
            for name, tree in trees.items()}  # fmt: skip


def jobs() -> set[str]:
    """The modules with a command line of their own."""
    return {
        name
        for name, tree in modules().items()
        if any(isinstance(node, ast.FunctionDef) and node.name == "main" for node in tree.body)
    }


def job_of(module: str) -> str | None:
    return module if module in jobs() else JOB_PARTS.get(module)


def test_the_jobs_are_found():
    assert {"demo", "demo_seeds", "reproduce", "gap", "curve", "keypoints", "keypoint_curve",
            "robustness", "compare"} <= jobs()  # fmt: skip


def test_no_job_imports_another_job_and_no_shared_module_imports_a_job():
    crossings = [
        f"{module} → {other}"
        for module, imports in graph().items()
        for other in imports
        if job_of(other) is not None and job_of(other) != job_of(module)
    ]
    assert crossings == []


def test_the_pipelines_import_one_another_at_module_level():
    """A function-level import between the pipelines would be there to hide a cycle."""
    hidden = [
        f"{m} → {o}" for m, imports in graph().items() for o, inner in imports.items() if inner
    ]
    assert hidden == []


def test_the_import_graph_has_no_cycle():
    edges = graph()
    state: dict[str, str] = {}

    def visit(module: str, path: list[str]) -> list[str] | None:
        state[module] = "open"
        for other in edges[module]:
            if state.get(other) == "open":
                return [*path, module, other]
            if other not in state and (cycle := visit(other, [*path, module])):
                return cycle
        state[module] = "done"
        return None

    for module in edges:
        if module not in state:
            assert visit(module, []) is None
