"""The architecture as a test: the import graph of the three packages has no cycle and no arrow against
the dependency direction lumped <- fullcar_bullet <- pipeline, the layers inside lumped are respected, and
the heavy or optional libraries are imported only where docs/architecture.md says.

The graph is read from the source (ast), every import counted wherever it stands (a function-level import
is still a dependency), except those under ``if TYPE_CHECKING:`` (type hints only)."""

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("lumped", "fullcar_bullet", "pipeline")
PACKAGE_RANK = {"lumped": 0, "fullcar_bullet": 1, "pipeline": 2}
# layers of lumped, lowest first: a module may import its own subpackage and lower layers only
LUMPED_LAYERS = (
    {"lumped.errors", "lumped.signals", "lumped.provenance", "lumped.schema", "lumped"},
    {"lumped.vehicle"},
    {"lumped.excitation"},
    {"lumped.models"},
    {"lumped.evaluation"},
    {"lumped.study"},
)
# third-party modules and the only modules that may import them
RESTRICTED = {
    "pybullet": ("fullcar_bullet",),
    "matplotlib": ("pipeline.plots",),
    "mcap": ("pipeline.mcap_io",),
    "rerun": ("pipeline.replay",),
}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _imports(name: str, path: Path, modules: dict[str, Path]) -> set[str]:
    """Every module ``name`` imports (project modules resolved to the deepest known module)."""
    tree = ast.parse(path.read_text())
    skip = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and _is_type_checking(node):
            skip.update(id(n) for b in node.body for n in ast.walk(b))
    base = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = base.split(".")
                parts = parts[:len(parts) - (node.level - 1)]
                mod = ".".join(parts + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in modules)
    return out


def _graph() -> dict[str, set[str]]:
    """The import graph of the tree at ROOT (a fresh copy: the tests may change theirs)."""
    return {n: set(deps) for n, deps in _graph_at(ROOT).items()}


@functools.cache
def _graph_at(root: Path) -> dict[str, set[str]]:
    """Parsed once per tree and test process: six tests read the same graph of the repository (about
    a second of parsing each); the fake tree of the checker's own test has another root."""
    modules = _modules()
    return {n: _imports(n, p, modules) for n, p in modules.items()}


def _layer(module: str) -> int:
    parts = module.split(".")
    key = ".".join(parts[:2]) if len(parts) > 1 else parts[0]
    for rank, layer in enumerate(LUMPED_LAYERS):
        if key in layer:
            return rank
    raise AssertionError(f"{module} is in no layer of LUMPED_LAYERS: add it to the architecture")


def _project(graph):
    return {n: {m for m in deps if m.split(".")[0] in PACKAGES and m in graph and m != n}
            for n, deps in graph.items()}


def test_no_import_cycles():
    graph = _project(_graph())
    # a package's __init__ importing its own submodules is how it re-exports its API, not a cycle
    # between layers; it is cut from the graph so that a real cycle between two modules still shows
    for n in graph:
        graph[n] = {m for m in graph[n] if not (m.startswith(n + ".") and (ROOT / n.replace(".", "/")).is_dir())}
    state: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for m in sorted(graph[n]):
            if state.get(m) == 1:
                cycles.append(stack[stack.index(m):] + [m])
            elif m not in state:
                visit(m)
        stack.pop()
        state[n] = 2

    for n in sorted(graph):
        if n not in state:
            visit(n)
    assert not cycles, "import cycles: " + "; ".join(" -> ".join(c) for c in cycles)


def test_imports_follow_the_dependency_direction():
    bad = []
    for n, deps in _project(_graph()).items():
        top = n.split(".")[0]
        for m in deps:
            if PACKAGE_RANK[m.split(".")[0]] > PACKAGE_RANK[top]:
                bad.append(f"{n} imports {m} (against lumped <- fullcar_bullet <- pipeline)")
            elif top == "lumped" and m.split(".")[0] == "lumped" and _layer(m) > _layer(n):
                bad.append(f"{n} imports {m} (a higher layer of lumped)")
    assert not bad, "\n".join(sorted(bad))


@pytest.mark.parametrize("library", sorted(RESTRICTED))
def test_restricted_libraries_are_imported_only_where_allowed(library):
    allowed = RESTRICTED[library]
    bad = [n for n, deps in _graph().items()
           if any(d == library or d.startswith(library + ".") for d in deps)
           and not any(n == a or n.startswith(a + ".") for a in allowed)]
    assert not bad, f"{library} imported by {bad}; allowed only in {allowed}"


def test_the_checker_sees_a_cycle_and_a_wrong_arrow(tmp_path, monkeypatch):
    """The checks above can fail: a fake tree with a cycle and a back-arrow is caught."""
    for pkg in PACKAGES:
        (tmp_path / pkg).mkdir()
        (tmp_path / pkg / "__init__.py").write_text("")
    (tmp_path / "lumped" / "errors.py").write_text("import lumped.signals\n")
    (tmp_path / "lumped" / "signals.py").write_text("from lumped import errors\nimport pipeline.job\n")
    (tmp_path / "pipeline" / "job.py").write_text("")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    with pytest.raises(AssertionError, match="lumped.errors -> lumped.signals -> lumped.errors"):
        test_no_import_cycles()
    with pytest.raises(AssertionError, match="lumped.signals imports pipeline.job"):
        test_imports_follow_the_dependency_direction()


def test_the_report_writer_imports_no_numba():
    """pipeline.report is a plain HTML writer: importing it must not pull in the simulation stack."""
    code = ("import sys, pipeline.report; bad = [m for m in ('numba', 'scipy', 'pybullet', 'lumped.models') "
            "if m in sys.modules]; assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
