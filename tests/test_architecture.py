"""The rooms of the code and the imports each may make (docs/architecture.md), as a test.

Every project import of every module under ``simulator/`` and ``phm/`` (at module top or
not) is checked against its room's allowed targets; no module may import, or reach through
an imported module, another module's private (underscore) name.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: The one simulator module every room may import: the distribution's version (stdlib only).
VERSION = "simulator.version"
#: Pure data-contract modules of phm.data: they read and write bench data too, so they never
#: drive the simulator.
DATA_CONTRACT = ("phm.data.format", "phm.data.manifest", "phm.data.schema", "phm.data.gear_train",
                 "phm.data.importer", "phm.data")
DOMAIN = ("phm.data", "phm.features", "phm.diagnosis", "phm.prognosis", "phm.report")

#: room (module prefix, most specific first) -> allowed import prefixes.
RULES: list[tuple[str, tuple[str, ...]]] = [
    ("simulator", ("simulator",)),
    ("phm.errors", ()),
    ("phm.data.generate", ("phm.data", "phm.errors", "simulator")),
    ("phm.data.recipe", ("phm.data", "phm.errors", "simulator")),
    *((m, ("phm.data", "phm.errors", VERSION)) for m in DATA_CONTRACT),
    ("phm.features", ("phm.features", "phm.data", "phm.errors", VERSION)),
    ("phm.diagnosis", ("phm.diagnosis", "phm.features", "phm.data", "phm.errors", VERSION)),
    ("phm.prognosis", ("phm.prognosis", "phm.errors", "simulator.crack", VERSION)),
    ("phm.report", ("phm.report", "phm.diagnosis", "phm.prognosis", "phm.features", "phm.data", "phm.errors",
                    VERSION)),
    ("phm.studies", ("phm.studies", *DOMAIN, "phm.errors", "simulator")),
    ("phm.steps", ("phm.steps", "phm.studies", *DOMAIN, "phm.errors", "simulator")),
    ("phm.pipeline", ("phm.pipeline", "phm.steps", "phm.errors", VERSION)),
    ("phm.cli", ("phm",  "simulator")),
    ("phm.__main__", ("phm.cli",)),
    ("phm", (VERSION,)),
]


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules():
    for top in ("simulator", "phm"):
        for path in sorted((ROOT / top).rglob("*.py")):
            yield _module_name(path), path


def _room(module: str) -> tuple[str, tuple[str, ...]]:
    for prefix, allowed in RULES:
        if module == prefix or module.startswith(prefix + "."):
            return prefix, allowed
    raise AssertionError(f"{module}: in no room of RULES")


def _within(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def _project_imports(tree: ast.AST, module: str):
    """(line, imported module, names) of every import of simulator/phm, relative ones resolved."""
    package = module if (ROOT / Path(*module.split(".")) / "__init__.py").exists() else module.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] in ("simulator", "phm"):
                    yield node.lineno, a.name, ()
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
            if base.split(".")[0] in ("simulator", "phm"):
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    is_module = (ROOT / Path(*sub.split("."))).with_suffix(".py").exists() or \
                        (ROOT / Path(*sub.split(".")) / "__init__.py").exists()
                    yield node.lineno, sub if is_module else base, () if is_module else (a.name,)


def test_every_room_imports_only_what_it_may():
    bad = []
    for module, path in _modules():
        room, allowed = _room(module)
        for line, target, _ in _project_imports(ast.parse(path.read_text()), module):
            if not any(_within(target, a) for a in allowed):
                bad.append(f"{path.relative_to(ROOT)}:{line}: {module} (room {room}) imports {target}")
    assert not bad, "\n".join(bad)


def test_no_module_uses_another_modules_private_names():
    bad = []
    for module, path in _modules():
        tree = ast.parse(path.read_text())
        aliases = {}
        for line, target, names in _project_imports(tree, module):
            for n in names:
                if n.startswith("_") and not n.startswith("__"):
                    bad.append(f"{path.relative_to(ROOT)}:{line}: imports {target}.{n}")
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    if a.name.split(".")[0] in ("simulator", "phm"):
                        aliases[a.asname or a.name.split(".")[0]] = a.name
            elif isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] in ("simulator", "phm"):
                for a in node.names:
                    aliases[a.asname or a.name] = f"{node.module}.{a.name}"
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno}: {node.value.id}.{node.attr}")
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize("package", ["phm.data.format", "phm.data.manifest", "phm.features", "phm.diagnosis",
                                     "phm.prognosis"])
def test_the_bench_data_rooms_load_no_simulator_physics(package):
    """Imported on their own, the data format, features and diagnosis load nothing of the
    simulator but its version (they work on bench data), and prognosis nothing but the growth
    law (and what it is built on)."""
    code = f"import sys, {package}; print(' '.join(m for m in sys.modules if m.split('.')[0] == 'simulator'))"
    loaded = set(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                                cwd=ROOT).stdout.split())
    allowed = {"simulator", VERSION}
    if package == "phm.prognosis":
        allowed |= {"simulator.crack", "simulator.geometry", "simulator.params", "simulator.validation"}
    assert loaded <= allowed, sorted(loaded - allowed)
