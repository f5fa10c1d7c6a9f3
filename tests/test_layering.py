"""The numerical core never imports MuJoCo or dm_control (STYLE.md: imports point one way)."""

import subprocess
import sys

CORE = (
    "mjlos", "mjlos.errors", "mjlos.jit", "mjlos.vec3", "mjlos.config", "mjlos.params",
    "mjlos.diagnostics", "mjlos.geometry", "mjlos.los", "mjlos.fields", "mjlos.modulation",
    "mjlos.avoidance", "mjlos.step", "mjlos.controller", "mjlos.world", "mjlos.episode",
    "mjlos.metrics", "mjlos.io", "mjlos.methods", "mjlos.study",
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
