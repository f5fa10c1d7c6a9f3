"""The run folder: the one writer and the one reader of a finished run's files.

A run folder holds ``scenario.json`` (a :class:`~mjlos.core.world.World`), ``trajectory.npz``
(one row per control step, the initial state included), ``metrics.json`` and, for MuJoCo runs,
``world.xml``. :func:`write_run` writes them, each atomically (:mod:`mjlos.io`), the metrics
last, so their presence means the folder is complete; :func:`load_run` reads them back, once,
checked. Only ``t``, ``x_u`` and ``x_v`` are required; every other column is optional and the
viewers skip what is missing, so older run folders still work.

A run folder is data, never code: a damaged file is an :class:`InputError` naming it, and a
``world.xml`` that would make MuJoCo read other files (``<include>``, a ``file=`` asset, an
asset folder) is refused; mjlos writes none of those.
"""

from __future__ import annotations

import json
import os
import xml.etree.ElementTree as ET
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.lib.npyio import NpzFile

from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.io import atomic_savez, atomic_write_json, atomic_write_text, ensure_writable_dir

__all__ = [
    "COLUMNS",
    "MAX_TEXT_BYTES",
    "MAX_TRAJECTORY_BYTES",
    "OUTPUT_FILES",
    "REQUIRED",
    "RUN_FILES",
    "RunDir",
    "check_arrays",
    "check_world_xml",
    "load_run",
    "los_verdict",
    "run_files",
    "write_run",
]

OUTPUT_FILES = ("scenario.json", "world.xml", "trajectory.npz", "metrics.json")  # by write_run()

# What mjlos reads or writes in a run, study, sweep or soak folder: no output option may name one.
RUN_FILES = (*OUTPUT_FILES, "results.jsonl", "study.json", "sweep.json", "rows.csv",
             "rows.parquet", "summary.md", "summary.json", "soak.jsonl")  # fmt: skip
MAX_TEXT_BYTES = 64 * 2**20  # metrics.json and world.xml are read up to this size (64 MiB)
MAX_TRAJECTORY_BYTES = 2 * 2**30  # trajectory.npz's columns, unpacked, at most 2 GiB in all
# MJCF that makes MuJoCo open other files: refused in a run folder's world.xml
_FILE_ATTRIBUTES = ("file", "meshdir", "texturedir", "assetdir")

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
        """The MJCF the run simulated: ``world.xml``, else rebuilt from the scenario (a rollout's
        point vehicles drawn as the kinematic model's)."""
        if self.xml is not None:
            return self.xml
        from mjlos.sim import mjcf

        return mjcf.to_xml(self.world, "kinematic" if self.fidelity == "rollout" else self.fidelity)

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


def run_files(folder: str | os.PathLike, what: str = "the run folder") -> dict[Path, str]:
    """``{path: what it is}`` for ``folder`` and each of its :data:`RUN_FILES`: what an output
    option must never name (:func:`mjlos.io.check_output`'s ``protected``)."""
    f = Path(folder)
    return {f: f"{what} {str(f)!r}", **{f / n: f"{n} of {what} {str(f)!r}" for n in RUN_FILES}}


def check_world_xml(xml: str, source: str = "world.xml") -> str:
    """``xml`` if it is MJCF that reads no other file, else ``InputError`` naming the element."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as e:
        raise InputError(f"{source}: not valid XML ({e})") from None
    for el in root.iter():
        refs = [f"{a}={el.attrib[a]!r}" for a in _FILE_ATTRIBUTES if a in el.attrib]
        if el.tag == "include" or refs:
            what = " ".join([f"<{el.tag}", *refs]) + ">"
            raise InputError(
                f"{source}: {what} refused: a run folder's world.xml is data and may read no "
                "other file (mjlos writes none); delete it to rebuild the model from scenario.json"
            )
    return xml


def _read_text(path: Path) -> str:
    try:
        with path.open("rb") as fh:
            raw = fh.read(MAX_TEXT_BYTES + 1)
    except OSError as e:
        raise InputError(f"{path}: cannot read ({e.strerror or e})") from None
    if len(raw) > MAX_TEXT_BYTES:
        raise InputError(f"{path}: larger than {MAX_TEXT_BYTES // 2**20} MiB (is it mjlos's?)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise InputError(f"{path}: not UTF-8 text (byte {e.start})") from None


_NPZ_ERRORS = (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error)


def _damaged(path: Path, error: Exception) -> InputError:
    return InputError(
        f"{path}: cannot read ({error or type(error).__name__}; damaged or cut short?)"
    )


def _read_trajectory(path: Path) -> dict[str, np.ndarray]:
    try:
        z = np.load(path, allow_pickle=False)
    except _NPZ_ERRORS as e:
        raise _damaged(path, e) from None
    if not isinstance(z, NpzFile):  # a bare .npy under the .npz name
        raise InputError(f"{path}: not an .npz archive")
    with z:
        size = sum(i.file_size for i in z.zip.infolist())
        if size > MAX_TRAJECTORY_BYTES:
            raise InputError(
                f"{path}: {size / 2**30:.1f} GiB unpacked; a trajectory holds at most "
                f"{MAX_TRAJECTORY_BYTES // 2**30} GiB"
            )
        try:
            return {k: z[k] for k in z.files}
        except _NPZ_ERRORS as e:
            raise _damaged(path, e) from None


def _read_metrics(path: Path) -> dict:
    try:
        metrics = json.loads(_read_text(path))
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not valid JSON ({e.msg})") from None
    except RecursionError:
        raise InputError(f"{path}: JSON nested too deeply") from None
    if not isinstance(metrics, dict):
        raise InputError(f"{path}: expected a JSON object")
    return metrics


def load_run(path: str | os.PathLike) -> RunDir:
    """Read ``path`` (a run directory); ``InputError`` naming the missing, damaged or refused file
    or the bad column."""
    p = Path(path)
    if not p.is_dir():
        raise InputError(f"run directory {str(p)!r} does not exist or is not a directory")
    for name in ("scenario.json", "trajectory.npz"):
        if not (p / name).is_file():
            raise InputError(f"run directory {str(p)!r}: missing {name}")
    world = World.load(p / "scenario.json")
    arrays = check_arrays(_read_trajectory(p / "trajectory.npz"), source=str(p / "trajectory.npz"))
    metrics = _read_metrics(p / "metrics.json") if (p / "metrics.json").is_file() else {}
    xml = None
    if (p / "world.xml").is_file():
        xml = check_world_xml(_read_text(p / "world.xml"), str(p / "world.xml"))
    return RunDir(p, world, arrays, metrics, xml)


def write_run(
    folder: str | os.PathLike,
    world: World,
    columns: dict[str, np.ndarray],
    metrics: dict,
    xml: str | None = None,
) -> Path:
    """Write a run folder (created if needed): ``scenario.json``, ``world.xml`` (when ``xml`` is
    given), ``trajectory.npz`` (``columns``, T rows each) and ``metrics.json``, each atomically;
    the metrics last, so their presence means the folder is complete."""
    out = ensure_writable_dir(folder, "folder")
    world.save(out / "scenario.json")
    if xml is not None:
        atomic_write_text(out / "world.xml", xml)
    atomic_savez(out / "trajectory.npz", **columns)
    atomic_write_json(out / "metrics.json", metrics)
    return out
