"""The package's imports run one way, down the data flow; this test keeps it so.

Every import of every module under rsmp_jax/ is read from its source (function-local imports too)
and resolved to the module it names. A module may import its own package, or a layer below its own.
The order, lowest first (also in docs/conventions.md):

    root < sim < mapping < data < nn < graph < models < train < eval | nav < campaign | objectnav < commands < cli

root: the modules at the package root beside cli.py (errors, files, configs, workers, classes,
frames); eval | nav and campaign | objectnav: beside each other, neither imports the other; commands: every
*/commands.py, which only cli.py imports. No module takes part in an import cycle.
"""

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rsmp_jax"
LAYERS = (("root",), ("sim",), ("mapping",), ("data",), ("nn",), ("graph",), ("models",), ("train",),
          ("eval", "nav"), ("campaign", "objectnav"), ("commands",), ("cli",))
RANK = {unit: rank for rank, units in enumerate(LAYERS) for unit in units}


def order_line() -> str:
    return " < ".join(" | ".join(units) for units in LAYERS)


def module_files() -> dict:
    """{dotted module name: path} of every module of the package."""
    files = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        files[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return files


def imported_modules(path: Path, modules: dict) -> set:
    """The package modules that `path` imports anywhere in its source."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, f"{path}: relative import"
            names = [f"{node.module}.{alias.name}" if f"{node.module}.{alias.name}" in modules else node.module
                     for alias in node.names]
        else:
            continue
        for name in names:
            while name and name not in modules:  # `import a.b.c` names a.b.c; an attribute names its module
                name = name.rpartition(".")[0]
            if name.startswith("rsmp_jax"):
                found.add(name)
    return found


def unit(module: str) -> str:
    parts = module.split(".")
    if parts[-1] in ("commands", "cli"):
        return parts[-1]
    return parts[1] if len(parts) > 2 or (len(parts) == 2 and (PACKAGE / parts[1]).is_dir()) else "root"


def import_graph() -> dict:
    modules = module_files()
    return {name: imported_modules(path, modules) - {name} for name, path in modules.items()}


def test_every_unit_has_a_layer_and_the_docs_state_the_same_order():
    units = {unit(m) for m in module_files()}
    assert units <= set(RANK), f"modules outside every layer: {sorted(units - set(RANK))}"
    conventions = (PACKAGE.parent / "docs" / "conventions.md").read_text()
    assert order_line() in conventions


def against_order(graph: dict) -> list:
    """The edges of `graph` ({module: imported modules}) that run against LAYERS."""
    edges = []
    for importer, imported in graph.items():
        a = unit(importer)
        for module in sorted(imported):
            b = unit(module)
            same_package = a == b and a not in ("commands", "cli")
            if not (same_package or RANK[b] < RANK[a]) or (b == "commands" and a != "cli"):
                edges.append(f"{importer} -> {module} ({a} -> {b})")
    return edges


def cycles(graph: dict) -> list:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while not component or component[-1] != v:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                found.append(sorted(component))

    for v in list(graph):
        if v not in index:
            visit(v)
    return found


def test_imports_run_down_the_layers():
    edges = against_order(import_graph())
    assert not edges, "imports against the layer order:\n" + "\n".join(edges)


def test_no_import_cycles():
    assert not cycles(import_graph())


def test_the_checkers_find_what_they_look_for():
    graph = {"rsmp_jax.sim.render": {"rsmp_jax.data.mcap_io"},      # sim -> data: against the order
             "rsmp_jax.data.build": {"rsmp_jax.sim.commands"},      # a library importing a command module
             "rsmp_jax.eval.run": {"rsmp_jax.nav.heads"},           # beside: neither imports the other
             "rsmp_jax.train.loop": {"rsmp_jax.data.dataset", "rsmp_jax.errors"},  # fine
             "rsmp_jax.sim.scene": {"rsmp_jax.sim.house"}, "rsmp_jax.sim.house": {"rsmp_jax.sim.scene"}}
    assert [e.split(" ")[0] for e in against_order(graph)] == ["rsmp_jax.sim.render", "rsmp_jax.data.build",
                                                                "rsmp_jax.eval.run"]
    assert cycles(graph) == [["rsmp_jax.sim.house", "rsmp_jax.sim.scene"]]
    # function-local imports are read too
    here = imported_modules(PACKAGE / "data" / "commands.py", module_files())
    assert "rsmp_jax.data.build" in here


def test_recordings_and_the_cli_load_without_jax():
    code = ("import sys, rsmp_jax.sim.episode, rsmp_jax.data.mcap_io, rsmp_jax.cli; rsmp_jax.cli.build_parser(); "
            "print(sorted(m for m in sys.modules if m == 'jax' or m.startswith('jax.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
