"""Module boundaries: no import cycle (imports inside functions count), no private name
imported across packages, and no stage importing a later one."""

import ast
import sys
from pathlib import Path

import smofdi

ROOT = Path(smofdi.__file__).parent

#: the workflow's stages, earliest first: a module may import its own stage or earlier ones
STAGES = [
    {"errors", "validation", "datafiles", "atmosphere", "reporting", "processes"},
    {"models"},
    {"faults", "plots"},
    {"observers"},
    {"design"},
    {"simulation"},
    {"closed_loop"},
    {"detection"},
    {"schedule"},
    {"ftc"},
    {"campaigns"},
    {"envelope", "aircraft"},
    {"paper"},
    {"cli", "__main__"},
]


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in ROOT.rglob("*.py")}


def imports(name: str, path: Path, known: set[str]) -> list[tuple[str, str, int]]:
    """``(imported module, imported name or '', line)`` for every import in the file,
    relative ones resolved, at any depth (function bodies included)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [(a.name, "", node.lineno) for a in node.names if a.name.startswith("smofdi")]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            if not source.startswith("smofdi"):
                continue
            for alias in node.names:
                child = f"{source}.{alias.name}"
                if child in known:  # "from package import submodule"
                    found.append((child, "", node.lineno))
                else:
                    found.append((source, alias.name, node.lineno))
    return found


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: {target for target, _, _ in imports(name, path, set(mods))}
            for name, path in mods.items()}


def test_every_import_resolves_to_a_module():
    mods = modules()
    for name, path in mods.items():
        for target, _, line in imports(name, path, set(mods)):
            assert target in mods, f"{path}:{line} imports {target}, which is not a module"


def find_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (or a module importing
    itself), by Tarjan's algorithm."""
    index, low, stack, on_stack, cycles = {}, {}, [], set(), []
    counter = [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in edges.get(v, ()):
                cycles.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return cycles


def test_no_import_cycle():
    assert find_cycles(graph()) == []


def test_the_checker_finds_a_cycle_through_function_imports(tmp_path, monkeypatch):
    package = tmp_path / "smofdi"
    (package / "sub").mkdir(parents=True)
    (package / "__init__.py").write_text("")
    (package / "sub" / "__init__.py").write_text("from .b import g\n")
    (package / "a.py").write_text("def f():\n    from .sub import b\n")
    (package / "sub" / "b.py").write_text("def g():\n    from ..a import f\n")
    (package / "c.py").write_text("from .a import f\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", package)
    assert find_cycles(graph()) == [["smofdi.a", "smofdi.sub.b"]]


def test_no_private_name_is_imported_across_packages():
    mods = modules()
    bad = []
    for name, path in mods.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for target, imported, line in imports(name, path, set(mods)):
            target_package = target if mods[target].name == "__init__.py" else \
                target.rpartition(".")[0]
            private = any(part.startswith("_") and not part.startswith("__")
                          for part in target.split(".") + [imported])
            if private and target_package != package:
                bad.append(f"{path.name}:{line} {target} {imported}")
    assert bad == []


def stage(name: str) -> int:
    top = name.split(".")[1] if "." in name else ""
    for rank, members in enumerate(STAGES):
        if top in members:
            return rank
    raise AssertionError(f"module {name} belongs to no stage; add it to STAGES")


def test_no_stage_imports_a_later_one():
    edges = graph()
    bad = [f"{source} -> {target}" for source, targets in edges.items() if source != "smofdi"
           for target in targets if target != "smofdi" and stage(target) > stage(source)]
    assert bad == []
