"""The layers point one way (`docs/architecture.md`): a module imports only its own layer or
lower ones, and imports `hrljax` at the top of the file, so what a module depends on is read
off its first lines.

Read from the source with `ast`; nothing is imported and nothing compiles.
"""

from __future__ import annotations

import ast
import pathlib

ROOT = pathlib.Path(__file__).resolve().parents[1] / "hrljax"

LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    # (layer, module prefixes), lowest first; the longest matching prefix wins
    ("base", ("hrljax.validation", "hrljax.io", "hrljax.batching", "hrljax.runtime")),
    ("envs", ("hrljax.envs", "hrljax")),  # the package root re-exports `make`, `registered`, `wrap`
    ("below agents", ("hrljax.networks", "hrljax.attacks", "hrljax.control")),
    ("agents", ("hrljax.agents", "hrljax.nav")),
    ("eval", ("hrljax.eval", "hrljax.video")),  # the pipelines render videos: `hrljax.video` is a library too
    ("runner", ("hrljax.runner",)),
    ("pipelines", ("hrljax.pipelines",)),
    ("cli", ("hrljax.train",)),
)
RANK = {name: i for i, (name, _) in enumerate(LAYERS)}

LAZY_ALLOWED: dict[tuple[str, str], str] = {
}
"""Function-level `hrljax` imports that may stay, `(module, imported module)` → the reason."""


def module_name(path: pathlib.Path) -> str:
    """`hrljax/agents/runs.py` → `hrljax.agents.runs`; a package's `__init__.py` is the package."""
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def layer_of(module: str) -> str:
    """The layer of `module` (`LAYERS`); AssertionError for a module no layer holds."""
    best, size = None, -1
    for name, prefixes in LAYERS:
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > size:
                best, size = name, len(prefix)
    assert best is not None, f"{module}: in no layer of tests/test_layers.py's LAYERS"
    return best


def _is_module(name: str) -> bool:
    path = ROOT.parent.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


def imports(path: pathlib.Path) -> list[tuple[str, bool, int]]:
    """`(imported hrljax module, inside a function, line)` for every import in the file;
    `from hrljax.x import y` names `hrljax.x.y` when `y` is a module, else `hrljax.x`."""
    tree, module = ast.parse(path.read_text()), module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = []

    def visit(node, in_function):
        for child in ast.iter_child_nodes(node):
            nested = in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda))
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    up = package.split(".")[: len(package.split(".")) - child.level + 1]
                    base = ".".join(up + ([base] if base else []))
                names = [f"{base}.{a.name}" if _is_module(f"{base}.{a.name}") else base for a in child.names]
            else:
                visit(child, nested)
                continue
            found.extend((n, in_function, child.lineno) for n in names if n == "hrljax" or n.startswith("hrljax."))

    visit(tree, False)
    return found


def _modules():
    return sorted(ROOT.rglob("*.py"))


def test_every_module_has_a_layer():
    assert len(_modules()) > 50
    for path in _modules():
        layer_of(module_name(path))


def test_no_module_imports_a_layer_above_its_own():
    upward = []
    for path in _modules():
        module = module_name(path)
        for imported, _, line in imports(path):
            mine, theirs = layer_of(module), layer_of(imported)
            if RANK[theirs] > RANK[mine]:
                upward.append(f"{module} -> {imported} (layer {theirs} above {mine}; line {line})")
    assert not upward, "imports that point up the layers:\n" + "\n".join(upward)


def test_hrljax_is_imported_at_the_top_of_each_file():
    lazy, used = [], set()
    for path in _modules():
        module = module_name(path)
        for imported, in_function, line in imports(path):
            if in_function:
                if (module, imported) in LAZY_ALLOWED:
                    used.add((module, imported))
                else:
                    lazy.append(f"{module} -> {imported} (line {line})")
    assert not lazy, ("hrljax imports inside functions (move them to the top of the file, or add the pair "
                      "and its reason to LAZY_ALLOWED):\n" + "\n".join(lazy))
    stale = sorted(set(LAZY_ALLOWED) - used)
    assert not stale, f"LAZY_ALLOWED entries no longer needed: {stale}"


def test_the_checker_sees_an_upward_and_a_lazy_import(tmp_path, monkeypatch):
    pkg = tmp_path / "hrljax"
    (pkg / "envs").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "runner.py").write_text("")
    (pkg / "envs" / "__init__.py").write_text("")
    (pkg / "envs" / "bad.py").write_text("from hrljax import runner\n\ndef f():\n    from hrljax.envs import ok\n")
    (pkg / "envs" / "ok.py").write_text("")
    monkeypatch.setitem(globals(), "ROOT", pkg)
    found = imports(pkg / "envs" / "bad.py")
    assert found == [("hrljax.runner", False, 1), ("hrljax.envs.ok", True, 4)]
    assert RANK[layer_of("hrljax.runner")] > RANK[layer_of(module_name(pkg / "envs" / "bad.py"))]
