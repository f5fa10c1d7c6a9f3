"""The layers are folders and their imports point one way (STYLE.md; README "Layout").

Read from the sources (every ``import``, also those inside functions), not from a run, so a lazy
import cannot hide a circle. ``mjlos/__init__.py`` is the package's front door, not a layer: it
configures the GL backend (``mjlos.sim.gl``, which imports no MuJoCo) and names a few classes of
the core lazily.
"""

import ast
import subprocess
import sys
from pathlib import Path

import tomllib

ROOT = Path(__file__).resolve().parents[1]
# folder -> (layer, the layers it may import)
FOLDERS = {
    "mjlos": "base",
    "mjlos/core": "core",
    "mjlos/sim": "sim",
    "tasks": "tasks",
    "baselines": "baselines",
    "mjlos/experiments": "experiments",
    "mjlos/viz": "viz",
    "tools": "tools",
}
MAY_IMPORT = {
    "base": {"base"},
    "core": {"base", "core"},
    "sim": {"base", "core", "sim"},
    "tasks": {"base", "core", "sim", "tasks"},
    "baselines": {"base", "core", "baselines"},
    "experiments": {"base", "core", "sim", "tasks", "baselines", "experiments"},
    "viz": {"base", "core", "sim", "tasks", "baselines", "experiments", "viz"},
    "tools": {"base", "core", "sim", "tasks", "baselines", "experiments", "viz", "tools"},
}
# installed names of the folders (pyproject's package-dir)
PACKAGE = {
    "mjlos.core": "core",
    "mjlos.sim": "sim",
    "mjlos.tasks": "tasks",
    "mjlos.baselines": "baselines",
    "mjlos.experiments": "experiments",
    "mjlos.viz": "viz",
    "mjlos.tools": "tools",
}


def _layer_of_module(name: str) -> str | None:
    if name != "mjlos" and not name.startswith("mjlos."):
        return None
    for prefix, layer in PACKAGE.items():
        if name == prefix or name.startswith(prefix + "."):
            return layer
    parts = name.split(".")
    if len(parts) >= 2 and parts[1] in PACKAGE_ALIASES:
        return PACKAGE_ALIASES[parts[1]]
    return "base"


PACKAGE_ALIASES = {k.split(".")[1]: v for k, v in PACKAGE.items()}


def _imports(path: Path) -> list[tuple[int, str]]:
    """``(line, module)`` for every import of ``path`` (``from mjlos import x`` gives
    ``mjlos.x`` when ``x`` is a module of the package)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            for a in node.names:
                full = f"{node.module}.{a.name}"
                sub = ROOT / full.replace("mjlos.", "mjlos/", 1).replace(".", "/")
                is_module = sub.with_suffix(".py").exists() or sub.is_dir()
                out.append((node.lineno, full if is_module else node.module))
    return sorted(set(out))


def _sources():
    for folder, layer in FOLDERS.items():
        for path in sorted((ROOT / folder).glob("*.py")):
            yield path, layer


def test_every_import_points_down_the_layers():
    bad = []
    for path, layer in _sources():
        if path == ROOT / "mjlos" / "__init__.py":
            continue
        for line, name in _imports(path):
            target = _layer_of_module(name)
            if target is not None and target not in MAY_IMPORT[layer]:
                bad.append(f"{path.relative_to(ROOT)}:{line} ({layer}) imports {name} ({target})")
    assert not bad, "\n".join(bad)


def test_the_layers_form_a_dag():
    """The allowed graph itself has no circle but the self-loops (a folder's own modules)."""
    order = []
    left = {k: v - {k} for k, v in MAY_IMPORT.items()}
    while left:
        ready = [k for k, v in left.items() if not v - set(order)]
        assert ready, f"circle among {sorted(left)}"
        order += sorted(ready)
        for k in ready:
            del left[k]
    assert order[0] == "base" and order[-1] == "tools"


def test_every_source_folder_is_a_layer():
    """A new folder of sources must be given its place here."""
    found = {str(p.parent.relative_to(ROOT)) for p in ROOT.glob("**/*.py")}
    found = {
        f for f in found if not f.startswith((".", "tests", "build", "docs")) and "/." not in f
    }
    found = {f for f in found if "__pycache__" not in f and not f.startswith(("runs", "assets"))}
    assert found <= set(FOLDERS), sorted(found - set(FOLDERS))


def test_ruff_files_the_package_as_first_party():
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert cfg["tool"]["ruff"]["lint"]["isort"]["known-first-party"] == ["mjlos"]


def test_core_imports_no_mujoco():
    """Imported, the core and the base load no MuJoCo, dm_control or GLFW (and the sources of
    the core name none, even inside a function)."""
    core = [f"mjlos.core.{p.stem}" for p in sorted((ROOT / "mjlos/core").glob("*.py"))]
    base = [
        f"mjlos.{p.stem}" for p in sorted((ROOT / "mjlos").glob("*.py")) if p.stem != "__init__"
    ]
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in ["mjlos", *base, *core])
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'dm_control', 'glfw'))\n"
        + "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout
    for path in sorted((ROOT / "mjlos/core").glob("*.py")):
        named = {n.split(".")[0] for _, n in _imports(path)}
        assert not named & {"mujoco", "dm_control", "glfw"}, path
