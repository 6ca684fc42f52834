"""The package layout: each layer imports only the layers below it, and nothing below the
command line imports it (the rule stated in ``femshell/__init__.py``)."""

import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / "femshell"

#: layer of each module group; a module may import only from groups of a lower or equal layer
LAYERS = {
    "femshell.reference": 0, "femshell.solve.linalg": 0, "femshell.options": 0,
    "femshell.atomic": 0,
    "femshell.fem": 1, "femshell.post": 2, "femshell.solve": 3, "femshell.wrinkling": 4,
    "femshell.io": 5, "femshell.run": 6, "femshell.cli": 7, "femshell": 8,
    "femshell.sweep": 6,
}


def layer(module):
    """The layer of a dotted module name: its longest matching group prefix."""
    best = max((g for g in LAYERS if module == g or module.startswith(g + ".")), key=len)
    return LAYERS[best]


def module_name(path):
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def femshell_imports(path):
    """Every ``femshell...`` module a file imports, lazily or not (relative imports resolved)."""
    tree = ast.parse(path.read_text())
    package = module_name(path).rsplit(".", 1)[0] if path.name != "__init__.py" \
        else module_name(path)
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name for a in node.names if a.name.startswith("femshell"))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                name = ".".join(base + ([node.module] if node.module else []))
            else:
                name = node.module or ""
            if name.startswith("femshell"):
                yield name


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py"
                 or p.parent != PACKAGE)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: module_name(p))
def test_a_module_imports_only_lower_layers(path):
    own = module_name(path)
    for target in femshell_imports(path):
        if target == "femshell":          # the version string
            continue
        assert layer(target) <= layer(own), f"{own} imports {target} from a higher layer"


def test_the_physics_never_imports_the_command_line():
    for path in MODULES:
        if module_name(path) != "femshell.cli":
            assert "femshell.cli" not in set(femshell_imports(path)), module_name(path)
