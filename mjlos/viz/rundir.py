"""A finished run directory, read once and checked: the data contract of the viz tools.

A run directory holds ``scenario.json`` (a :class:`~mjlos.world.World`), ``trajectory.npz`` (one
row per control step, the initial state included), ``metrics.json`` and, for MuJoCo runs,
``world.xml``. Only ``t``, ``x_u`` and ``x_v`` are required; every other column is optional and
the viewers skip what is missing, so older run directories still work.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjlos.errors import InputError
from mjlos.world import World

__all__ = ["COLUMNS", "REQUIRED", "RunDir", "check_arrays", "load_run", "los_verdict"]

# Column name -> shape of one row; "nq" is the model's qpos size, checked against the model.
COLUMNS: dict[str, tuple] = {
    "t": (),
    "x_u": (3,),
    "x_v": (3,),
    "v_u": (3,),
    "v_v": (3,),
    "f_u": (3,),
    "f_v": (3,),
    "phi_los": (),
    "phi_bar": (),
    "sigma_blk": (),
    "delta_los_min": (),
    "e_d": (),
    "lyapunov": (),
    "lead": (),
    "eig_u": (3,),
    "eig_v": (3,),
    "basis_u": (3, 3),
    "m_u": (3, 3),
    "m_v": (3, 3),
    "clearance_u": (),
    "clearance_v": (),
    "los_exact": (),
    "los_ray": (),
    "los_analytic": (),
    "reward": (),
    "compute_time": (),
    "qpos": ("nq",),
}
REQUIRED = ("t", "x_u", "x_v")


def check_arrays(
    arrays: dict[str, np.ndarray], source: str = "trajectory"
) -> dict[str, np.ndarray]:
    """Check the required columns and the shape of every known one; return float/bool arrays.

    Raises ``InputError`` naming the column and its shape. Unknown columns pass through.
    """
    for name in REQUIRED:
        if name not in arrays:
            raise InputError(f"{source}: missing column {name!r} (needed: {', '.join(REQUIRED)})")
    T = len(np.asarray(arrays["t"]))
    if T == 0:
        raise InputError(f"{source}: column 't' is empty")
    out: dict[str, np.ndarray] = {}
    for name, value in arrays.items():
        a = np.asarray(value)
        row = COLUMNS.get(name)
        if row is not None:
            ok = a.ndim == 1 + len(row) and len(a) == T
            ok = ok and all(r == "nq" or s == r for s, r in zip(a.shape[1:], row))
            if not ok:
                want = "x".join(["T", *(str(r) for r in row)])
                raise InputError(
                    f"{source}: column {name!r} has shape {a.shape}, expected ({want}) with T={T}"
                )
            if a.dtype != bool:
                a = a.astype(float, copy=False)
        out[name] = a
    return out


def los_verdict(arrays) -> np.ndarray | None:
    """Each row's LOS verdict: the ray's if recorded, else the exact one, else ``None``."""
    for name in ("los_ray", "los_exact"):
        if name in arrays:
            return np.asarray(arrays[name]).astype(bool)
    return None


@dataclass(frozen=True, eq=False)
class RunDir:
    """One finished run: world, trajectory columns, metrics and (if written) the exact MJCF."""

    path: Path
    world: World
    arrays: dict[str, np.ndarray]
    metrics: dict = field(default_factory=dict)
    xml: str | None = None

    @property
    def steps(self) -> int:
        return len(self.arrays["t"]) - 1

    @property
    def fidelity(self) -> str:
        """``metrics["fidelity"]``, or ``"kinematic"`` for runs that do not say (rollouts)."""
        return str(self.metrics.get("fidelity", "kinematic"))

    def model_xml(self) -> str:
        """The MJCF the run simulated: ``world.xml``, else rebuilt from the scenario."""
        if self.xml is not None:
            return self.xml
        from mjlos import mjcf

        return mjcf.to_xml(self.world, self.fidelity)

    def properties(self) -> dict:
        """Recording properties: seed, preset, method, fidelity, steps, the full metrics, the
        controller config (``metrics["config"]``) and the world generator's config."""
        m = self.metrics
        return {
            "seed": m.get("seed", self.world.seed),
            "preset": m.get("preset", self.world.preset),
            "method": m.get("method", "unknown"),
            "fidelity": self.fidelity,
            "steps": self.steps,
            "run_dir": str(self.path),
            "metrics": m,
            "config": m.get("config"),  # the controller's, when the run wrote it
            "world_config": self.world.meta.get("config"),
        }


def load_run(path: str | os.PathLike) -> RunDir:
    """Read ``path`` (a run directory); ``InputError`` naming the missing file or bad column."""
    p = Path(path)
    if not p.is_dir():
        raise InputError(f"run directory {str(p)!r} does not exist or is not a directory")
    for name in ("scenario.json", "trajectory.npz"):
        if not (p / name).is_file():
            raise InputError(f"run directory {str(p)!r}: missing {name}")
    world = World.load(p / "scenario.json")
    try:
        with np.load(p / "trajectory.npz", allow_pickle=False) as z:
            raw = {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise InputError(f"{p / 'trajectory.npz'}: cannot read ({e})") from None
    arrays = check_arrays(raw, source=str(p / "trajectory.npz"))
    metrics: dict = {}
    if (p / "metrics.json").is_file():
        try:
            metrics = json.loads((p / "metrics.json").read_text())
        except json.JSONDecodeError as e:
            raise InputError(f"{p / 'metrics.json'}: not valid JSON ({e.msg})") from None
        if not isinstance(metrics, dict):
            raise InputError(f"{p / 'metrics.json'}: expected a JSON object")
    xml = (p / "world.xml").read_text() if (p / "world.xml").is_file() else None
    return RunDir(p, world, arrays, metrics, xml)
