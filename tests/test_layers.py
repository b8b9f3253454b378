"""Layers that only look down: the declaration in docs/architecture.md, checked
against every import of src/manipctl (function-level imports included)."""

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "manipctl"


def declared_layers() -> list[tuple[str, list[str]]]:
    """[(layer, [module prefixes])] from the block headed "# layers", lowest first."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    block = re.search(r"```text\n# layers[^\n]*\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md has no layers block"
    out = []
    for line in block.group(1).strip().splitlines():
        name, _, mods = line.partition(":")
        out.append((name.strip(), mods.split()))
    return out


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(module: str, source: str, is_package: bool, known: set) -> set[str]:
    """The manipctl modules that ``source`` imports, anywhere in it: ``from . import
    x`` is the module x where there is one, else a name of the package."""
    package = module if is_package else module.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "manipctl":
                continue
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in known else target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "manipctl")
    return found


def layer_of(module: str, layers) -> int | None:
    """The index of the layer whose longest listed prefix matches ``module``."""
    name = module.removeprefix("manipctl.") if module != "manipctl" else "manipctl"
    best, where = -1, None
    for i, (_, prefixes) in enumerate(layers):
        for p in prefixes:
            if (name == p or name.startswith(p + ".")) and len(p) > best:
                best, where = len(p), i
    return where


def violations(sources: dict[str, tuple[str, bool]], layers) -> list[str]:
    """Every import of a higher layer, as 'low (layer) imports high (layer)'."""
    known = set(sources)
    out = []
    for mod, (src, is_pkg) in sorted(sources.items()):
        mine = layer_of(mod, layers)
        for dep in sorted(imports_of(mod, src, is_pkg, known)):
            if dep not in known or dep == mod:
                continue  # a name imported from a module, not a module
            theirs = layer_of(dep, layers)
            if theirs is not None and mine is not None and theirs > mine:
                out.append(f"{mod} ({layers[mine][0]}) imports {dep} ({layers[theirs][0]})")
    return out


def package_sources() -> dict[str, tuple[str, bool]]:
    return {module_name(p): (p.read_text(), p.name == "__init__.py") for p in SRC.rglob("*.py")}


def test_every_module_has_a_layer():
    layers = declared_layers()
    missing = [m for m in package_sources() if layer_of(m, layers) is None]
    assert not missing, f"modules in no layer of docs/architecture.md: {missing}"


def test_no_module_imports_a_higher_layer():
    assert violations(package_sources(), declared_layers()) == []


@pytest.mark.parametrize(
    "module,code",
    [
        ("manipctl.simulate.results", "from ..scenarios.runner import run_scenario\n"),
        ("manipctl.errors", "def f():\n    from .cli import main\n    return main\n"),
        ("manipctl.robots.base", "def g():\n    import manipctl.simulate\n"),
        ("manipctl.control.base", "class C:\n    def m(self):\n        from ..scenarios import load_scenario\n"),
    ],
    ids=["top-level", "inside-a-function", "absolute-import", "inside-a-method"],
)
def test_the_check_catches_an_import_that_looks_up(module, code):
    sources = package_sources()
    src, is_pkg = sources[module]
    sources[module] = (src + "\n" + code, is_pkg)
    found = violations(sources, declared_layers())
    assert len(found) == 1 and found[0].startswith(module), found


def import_cycles(sources) -> list[list[str]]:
    """The strongly connected components of more than one module of the import graph
    (every import, function-level ones included): the circles."""
    known = set(sources)
    graph = {m: sorted(d for d in imports_of(m, s, p, known) if d in known and d != m)
             for m, (s, p) in sources.items()}  # fmt: skip
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):  # Tarjan's, iteratively deep enough for this package
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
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

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    assert import_cycles(package_sources()) == []


def test_the_circle_check_catches_a_circle():
    sources = package_sources()
    src, is_pkg = sources["manipctl.scenarios.claims"]
    sources["manipctl.scenarios.claims"] = (src + "\ndef f():\n    from .runner import simulate_scenario\n", is_pkg)
    assert import_cycles(sources) == [sorted(["manipctl.scenarios.claims", "manipctl.scenarios.runner",
                                              "manipctl.scenarios", "manipctl.scenarios.schema"])]  # fmt: skip
