"""The numerical core never imports MuJoCo or dm_control (STYLE.md: imports point one way)."""

import subprocess
import sys

CORE = (
    "mjlos", "mjlos.errors", "mjlos.jit", "mjlos.vec3", "mjlos.config", "mjlos.params",
    "mjlos.diagnostics", "mjlos.geometry", "mjlos.los", "mjlos.fields", "mjlos.modulation",
    "mjlos.avoidance", "mjlos.step", "mjlos.controller", "mjlos.world", "mjlos.episode",
    "mjlos.metrics", "mjlos.io", "mjlos.methods", "mjlos.study", "mjlos.stats", "mjlos.backends",
    "mjlos.compare", "mjlos.reproduce",
)  # fmt: skip


def test_core_imports_no_mujoco():
    code = (
        "import sys\n"
        + "".join(f"import {m}\n" for m in CORE)
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('mujoco', 'dm_control', 'glfw'))\n"
        + "print(','.join(bad))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", out.stdout


def test_leaf_modules_import_nothing_of_the_controller():
    """The modules others import (errors, the diagnostics layout and its checks, the jit
    helpers) import no other mjlos module but these leaves: no import circles to hide."""
    leaves = {"mjlos.errors", "mjlos.diagnostics", "mjlos.jit"}
    code = (
        "import sys, builtins\n"
        "seen = []\n"
        "real = builtins.__import__\n"
        "def spy(name, globals=None, *a, **k):\n"
        "    if globals and globals.get('__name__') in "
        + repr(leaves)
        + " and name.startswith('mjlos'):\n"
        "        seen.append((globals['__name__'], name))\n"
        "    return real(name, globals, *a, **k)\n"
        "builtins.__import__ = spy\n"
        + "".join(f"import {m}\n" for m in sorted(leaves))
        + "print(repr(seen))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    imports = eval(out.stdout.strip())
    assert all(name in leaves for _, name in imports), imports
