"""Running episodes and resumable studies over seeds: the library behind ``mjlos run``.

``run(world, RunOptions(...)) -> Episode`` runs one method in one world at one fidelity
(``"rollout"``: the pure kinematic plant; ``"kinematic"``/``"dynamic"``: MuJoCo through the
dm_control task) and measures it. ``save(episode, folder)`` writes it; :func:`default_folder`
claims a folder for one run before it starts. ``run_study`` runs many seeds, appending each
finished row to ``results.jsonl`` (a :class:`mjlos.experiments.journal.Journal`: one writer at a time) at
once, and resumes from it: a row is reused only if it was made with exactly the same scenario
and options (its ``run_key``, recomputed from the row's own seed and method). A study folder
records its scenario and options in ``study.json``, and a rerun with others is refused, naming
them. :func:`parse_seeds` reads ``"0-49"``-style seed lists lazily (:class:`Seeds`).
"""

from __future__ import annotations

import bisect
import dataclasses
import hashlib
import itertools
import json
import math
import os
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mjlos import checks
from mjlos.core.config import ControllerConfig
from mjlos.core.missions import Mission
from mjlos.core.scenarios import NoisyPolicy, Scene, noise_buffer, scenario, scenario_noise
from mjlos.core.world import World
from mjlos.errors import InputError
from mjlos.experiments.backends import imap_unordered
from mjlos.experiments.episode import KinematicPlant, Plant, Trajectory, run_episode
from mjlos.experiments.journal import (
    Journal,
    check_record,
    describe,
    flat_keys,
    folder_record,
    read_lines,
    resume,
    rows_checked,
)
from mjlos.experiments.methods import METHODS, make_policy, method_config
from mjlos.experiments.metrics import derived_columns, episode_metrics, failure_cause
from mjlos.experiments.runfolder import OUTPUT_FILES, write_run
from mjlos.io import ensure_writable_dir, same_file, to_json, write_error

__all__ = [
    "FIDELITIES",
    "MAX_SEED",
    "Episode",
    "Job",
    "RowKeys",
    "RunOptions",
    "Seeds",
    "default_folder",
    "flat_keys",
    "load_rows",
    "output_clash",
    "parse_seeds",
    "run",
    "run_job",
    "run_jobs",
    "run_key",
    "run_study",
    "save",
    "scenario_record",
]

FIDELITIES = ("rollout", "kinematic", "dynamic")
MAX_SEED = checks.MAX_SEED  # seeds are integers in [0, MAX_SEED] (the rule: mjlos.checks)
# The fields of a results.jsonl row that a resume and a study's summary read, and their types.
ROW_FIELDS = {"seed": int, "run_key": str, "steps": int, "reached": bool, "collisions": int,
              "los_fraction_exact": float}  # fmt: skip
STUDY_FORMAT = "mjlos.study/2"  # study.json: the scenario and the options
CLAIM = ".mjlos-claim"  # in a default folder: the run_key of the run it belongs to


@dataclass(frozen=True)
class RunOptions:
    """Everything besides the world that changes an episode's result (the resume key)."""

    method: str = "proposed"
    fidelity: str = "kinematic"
    max_steps: int = 4000  # Section 3.3
    goal_tol: float = 1.0  # m
    stop_on_collision: bool = False
    config: ControllerConfig = field(default_factory=ControllerConfig)  # shared by all methods
    noise: float = 0.0  # localisation noise the policy sees, std per axis [m] (scenario "noisy")

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise InputError(f"method: expected one of {', '.join(METHODS)}, got {self.method!r}")
        if self.fidelity not in FIDELITIES:
            raise InputError(f"fidelity: expected one of {FIDELITIES}, got {self.fidelity!r}")
        object.__setattr__(self, "max_steps", checks.max_steps(self.max_steps))
        for name, check in (("goal_tol", checks.goal_tol), ("noise", checks.noise)):
            v = getattr(self, name)
            x = check(v, name)
            if not isinstance(v, (int, float)):  # numpy's: a plain float (a plain one is kept)
                object.__setattr__(self, name, x)
        if not isinstance(self.config, ControllerConfig):
            raise InputError(
                f"config: expected a ControllerConfig, got {type(self.config).__name__}"
            )

    def key(self) -> dict:
        return json.loads(to_json(dataclasses.asdict(self), indent=None))


@dataclass(frozen=True, eq=False)
class Episode:
    """One finished episode: where, how, what happened, and the measures."""

    world: World
    options: RunOptions
    trajectory: Trajectory
    metrics: dict
    config: ControllerConfig | None = None  # what the method ran with (noise widens the buffer)


def world_key(world: World) -> str:
    """A short hash of the scenario (obstacles, starts, goals, bounds)."""
    return hashlib.sha256(world.to_json().encode()).hexdigest()[:12]


def run_key(world: World, options: RunOptions) -> str:
    """A short hash of everything that decides a row: the scenario and the options."""
    return _run_key(world_key(world), options.key())


def _run_key(world: str, options: dict) -> str:
    text = to_json({"world": world, "options": options}, indent=None)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


class RowKeys:
    """``keys(seed, method) -> (world_key, run_key)``: the keys a row of that seed and method
    carries, for the worlds of ``world_for_seed`` and the options of ``options_for_method``;
    each world is built once (a few ms), each options key computed once."""

    def __init__(
        self,
        world_for_seed: Callable[[int], World],
        options_for_method: Callable[[str], RunOptions],
    ):
        self._world_for_seed = world_for_seed
        self._options_for_method = options_for_method
        self._worlds: dict[int, str] = {}
        self._options: dict[str, dict] = {}

    def __call__(self, seed: int, method: str) -> tuple[str, str]:
        if seed not in self._worlds:
            checks.world_seed(seed)
            self._worlds[seed] = world_key(self._world_for_seed(seed))
        if method not in self._options:
            self._options[method] = self._options_for_method(method).key()
        world = self._worlds[seed]
        return world, _run_key(world, self._options[method])


def _plant(world: World, options: RunOptions, cfg: ControllerConfig) -> Plant:
    if options.fidelity == "rollout":
        return KinematicPlant(world, cfg.dt)
    from mjlos.tasks import make_environment  # MuJoCo only when a MuJoCo fidelity is asked for
    from mjlos.tasks.plants import TaskPlant

    env = make_environment(
        world,
        options.fidelity,
        options.config,  # the task's observation uses the shared config, whatever the method
        max_steps=options.max_steps,
        goal_tol=options.goal_tol,
        stop_on_collision=options.stop_on_collision,
    )
    return TaskPlant(env)


def run(
    world: World, options: RunOptions | None = None, on_step: Callable | None = None
) -> Episode:
    """Run ``options.method`` in ``world`` at ``options.fidelity`` and measure the episode."""
    opts = options if options is not None else RunOptions()
    if METHODS[opts.method].chain is not None:
        return _run_chain(world, opts, on_step)
    size = vehicle_sizes(opts.fidelity)
    r_u, r_v, h_v = size
    world.validate(0.0, r_u, r_v, h_v)  # no vehicle starts or ends inside an obstacle
    # the keys of the scenario as given (a study's resume compares them before running it),
    # not of the world it is realised as when occluders appear
    wk = world_key(world)
    keys = {"world_key": wk, "run_key": _run_key(wk, opts.key())}
    shared = fidelity_config(opts.config, opts.fidelity)
    if opts.noise:  # the buffer covers the noise bound (scenario "noisy")
        shared = dataclasses.replace(shared, buffer=shared.buffer + noise_buffer(opts.noise))
    cfg = method_config(opts.method, shared)
    policy = make_policy(opts.method, world, shared, radius_u=r_u, radius_v=r_v, height_v=h_v)
    if opts.noise:
        policy = NoisyPolicy(policy, opts.noise, world.seed or 0)
    plant = _plant(world, opts, cfg)
    scene = Scene(world) if world.dynamic else None
    traj = run_episode(
        policy, plant, world.goal_u, world.goal_v, opts.max_steps, opts.goal_tol, on_step, scene
    )
    if scene is not None:  # where the occluders appeared: the world the episode happened in
        world = scene.realised()
    m = episode_metrics(
        traj, world, _target_lead(cfg), r_u, r_v, goal_tol=opts.goal_tol, height_v=h_v
    )
    m.update(plant.summary())
    if "los_ray" in traj.extras:
        m["los_fraction_ray"] = float(np.mean(traj.extras["los_ray"]))
    m.update(
        seed=world.seed,
        preset=world.preset,
        method=opts.method,
        fidelity=opts.fidelity,
        **keys,
    )
    m["failure"] = failure_cause(traj, world, m, r_u, r_v, h_v, opts.goal_tol)
    return Episode(world, opts, traj, m, cfg)


def _run_chain(world: World, opts: RunOptions, on_step: Callable | None) -> Episode:
    """A relay chain's method (:func:`mjlos.experiments.relays.run_chain`, the bare physics at a
    MuJoCo fidelity), its row in the study's terms."""
    from mjlos.experiments.relays import run_chain

    if opts.noise or world.dynamic or opts.stop_on_collision:
        raise InputError(
            f"method {opts.method}: the relay chain runs plain worlds only (no noise, no "
            "appearing or moving obstacles, no stop_on_collision)"
        )
    chain = METHODS[opts.method].chain
    cfg = method_config(opts.method, fidelity_config(opts.config, opts.fidelity))
    ep = run_chain(world, chain.relays, opts.fidelity, opts.config, chain, opts.max_steps,
                   opts.goal_tol, on_step)  # fmt: skip
    wk = world_key(world)
    m = dict(ep.metrics, method=opts.method, world_key=wk, run_key=_run_key(wk, opts.key()))
    return Episode(world, opts, ep.trajectory, m, cfg)


def fidelity_config(config: ControllerConfig, fidelity: str) -> ControllerConfig:
    """:func:`mjlos.sim.vehicles.fidelity_config` (the dynamic quadrotor's command limits),
    importing MuJoCo only for the dynamic fidelity."""
    if fidelity != "dynamic":
        return config
    from mjlos.sim.vehicles import fidelity_config as vehicles_config

    return vehicles_config(config, fidelity)


def vehicle_sizes(fidelity: str):
    """The vehicles' sizes at a fidelity, read from its models (:func:`mjlos.sim.mjcf.vehicle_sizes`;
    the rollout uses the kinematic ones)."""
    from mjlos.sim import mjcf  # reads the vehicle assets with MuJoCo

    return mjcf.vehicle_sizes("kinematic" if fidelity == "rollout" else fidelity)


def _target_lead(cfg: ControllerConfig) -> float:
    return 0.0 if cfg.uav_goal == "independent" else float(cfg.lead)


def save(episode: Episode, folder: str | os.PathLike) -> Path:
    """The episode's run folder (:func:`mjlos.experiments.runfolder.write_run`): the scenario,
    ``world.xml`` (MuJoCo runs), the trajectory with its derived columns and the metrics (with
    the controller configuration the run actually used)."""
    world, opts, traj = episode.world, episode.options, episode.trajectory
    used = episode.config or method_config(opts.method, fidelity_config(opts.config, opts.fidelity))
    xml = None
    if opts.fidelity != "rollout":
        from mjlos.sim import mjcf

        xml = mjcf.to_xml(world, opts.fidelity)
    derived = derived_columns(traj, world, vehicle_sizes(opts.fidelity).height_v)
    metrics = {**episode.metrics, "options": opts.key(), "config": dataclasses.asdict(used)}
    return write_run(folder, world, {**traj.columns(), **derived}, metrics, xml)


def _row_problem(r) -> str | None:
    if not isinstance(r, dict):
        return "not a result row"
    for name, kind in ROW_FIELDS.items():
        v = r.get(name)
        ok = (
            isinstance(v, (int, float)) and not isinstance(v, bool)
            if kind is float
            else isinstance(v, kind) and (kind is bool or not isinstance(v, bool))
        )
        if not ok:
            return f"not a result row (field {name!r}: {v!r})"
    return None


NOT_JSON = "not a JSON row (cut short by an interruption?)"


def result_row(value) -> tuple[dict | None, str | None]:
    """``(row, None)`` if a journal line's JSON ``value`` is a result row (it holds
    :data:`ROW_FIELDS` with their types), else ``(None, why not)``."""
    if value is None:
        return None, NOT_JSON
    problem = _row_problem(value)
    return (None, problem) if problem else (value, None)


def load_rows(path: Path) -> tuple[list[dict], list[str]]:
    """The rows of a ``results.jsonl`` and a note for each line that is not one (skipped: its
    seed is run again). A row must hold :data:`ROW_FIELDS` with their types."""
    rows, notes = [], []
    for number, value in read_lines(path):
        row, problem = result_row(value)
        if problem:
            notes.append(f"line {number}: {problem}")
        else:
            rows.append(row)
    return rows, notes


def scenario_record(preset: str, kind: str, mission: Mission) -> dict:
    """What decides a study's worlds besides the seed: the preset, the scenario kind and the
    mission's geometry (its lead, altitude and UAV start; not its name)."""
    return {"preset": preset, "kind": kind,
            "mission": {"lead": float(mission.lead), "altitude": float(mission.altitude),
                        "start_ahead": float(mission.start_ahead)}}  # fmt: skip


def _study_record(options: RunOptions, setup: dict | None) -> dict:
    scenario = None
    if setup is not None:
        mission = setup["mission"]
        scenario = (
            scenario_record(setup["preset"], setup["kind"], mission)
            if isinstance(mission, Mission)
            else json.loads(to_json(setup, indent=None))
        )
    return folder_record(STUDY_FORMAT, options.key(), scenario)


def _check_study_record(path: Path, want: dict) -> dict | None:
    """The folder's ``study.json`` (:func:`mjlos.experiments.journal.check_record`), refused,
    naming every difference, where it records another scenario or other options."""

    def refusal(diff: list) -> InputError:
        return InputError(
            f"{path.parent}: the study there was run with other options ({describe(diff)}); "
            "rerun with the same options to resume, or use another --out folder"
        )

    return check_record(path, want, "study record", refusal)


def run_study(
    seeds: Iterable[int],
    world_for_seed: Callable[[int], World],
    options: RunOptions,
    out: Path | None = None,
    on_row: Callable[[dict, bool], None] | None = None,
    setup: dict | None = None,
) -> list[dict]:
    """Run every seed; with ``out``, append each finished row to ``out/results.jsonl`` at once
    and reuse the rows already there that have the same ``run_key`` (same scenario, same
    options). An interruption keeps every finished row.

    ``out/study.json`` records the options and, with ``setup`` (``{"preset", "kind",
    "mission"}``: what ``world_for_seed`` builds its worlds from), the scenario; a rerun with
    others is refused before anything runs, naming every difference, and so is a second study
    while one writes the folder. Each row of the journal is checked against the keys recomputed
    from its own seed and method: one that does not match (edited, or of another method) is
    dropped, with one warning line, and its seed runs again. In a folder without a record (or
    with one from before the scenario was recorded) such a row is refused instead.

    ``on_row(row, reused)`` is called as each seed is done.
    """
    if out is None:
        return _run_seeds(seeds, world_for_seed, options, {}, None, on_row)
    out = Path(out)
    record = _study_record(options, setup)

    def read(journal: Journal, trusted: bool) -> dict[int, dict]:
        return _study_rows(journal, world_for_seed, options, record, trusted)

    with resume(out / "results.jsonl", "study", out / "study.json", record,
                _check_study_record, read) as (journal, done):  # fmt: skip
        return _run_seeds(seeds, world_for_seed, options, done, journal, on_row)


def _study_rows(
    journal: Journal, world_for_seed, options: RunOptions, record: dict, trusted: bool
) -> dict[int, dict]:
    """The journal's rows by seed, each checked against its seed's keys; the others dropped
    (one warning line) or, where the folder's record does not vouch for its rows, refused."""
    keys = RowKeys(world_for_seed, lambda m: dataclasses.replace(options, method=m))
    labels = {"method": options.method, "fidelity": options.fidelity}
    if "scenario" in record:
        labels["preset"] = record["scenario"]["preset"]

    def refuse(row: dict, problem: str) -> InputError:
        return _refusal(journal.path, row, keys, options.method, problem)

    rows, _ = rows_checked(journal, result_row, labels, METHODS, keys, None if trusted else refuse,
                        ("its seed runs again", "their seeds run again"))  # fmt: skip
    return {row["seed"]: row for row in rows}


def _refusal(path: Path, row: dict, keys: RowKeys, method: str, problem: str) -> InputError:
    s = row["seed"]
    try:
        world, key = keys(s, method)
    except InputError:
        world = key = None
    if key is not None and row["run_key"] != key:
        what = (
            "another scenario (world_key "
            f"{row.get('world_key')} there, {world} now: another --preset or --mission?)"
            if row.get("world_key") not in (None, world)
            else f"other options or another scenario (run_key {row['run_key']} there, {key} now)"
        )
    else:
        what = f"another scenario or with other options ({problem})"
    return InputError(f"{path}: seed {s} was run in {what}; use another --out folder")


def _run_seeds(
    seeds: Iterable[int],
    world_for_seed: Callable[[int], World],
    options: RunOptions,
    done: dict[int, dict],
    journal: Journal | None,
    on_row: Callable[[dict, bool], None] | None,
) -> list[dict]:
    """Each seed's row: ``done``'s, else run now (and appended to the journal)."""
    results = []
    for s in seeds:
        row = done.get(s)
        reused = row is not None
        if not reused:
            row = run(world_for_seed(s), options).metrics
            if journal is not None:
                journal.append(row)
                done[s] = row
        results.append(row)
        if on_row is not None:
            on_row(row, reused)
    return results


class Seeds(Sequence):
    """A lazy, duplicate-free list of seeds: the concatenation of ``ranges`` (built from text by
    :func:`parse_seeds`). Its length and items are computed, never stored."""

    def __init__(self, ranges: Sequence[range], text: str = ""):
        self.ranges = tuple(ranges)
        self.text = text or ",".join(
            str(r.start) if len(r) == 1 else f"{r.start}-{r.stop - 1}" for r in self.ranges
        )
        self._ends = list(itertools.accumulate(len(r) for r in self.ranges))

    def __len__(self) -> int:
        return self._ends[-1] if self._ends else 0

    def __iter__(self) -> Iterator[int]:
        return itertools.chain.from_iterable(self.ranges)

    def __contains__(self, x) -> bool:
        return any(x in r for r in self.ranges)

    def __getitem__(self, i: int) -> int:
        if isinstance(i, slice):
            raise TypeError("Seeds: slicing is not supported; iterate instead")
        n = len(self)
        if i < 0:
            i += n
        if not 0 <= i < n:
            raise IndexError("Seeds index out of range")
        k = bisect.bisect_right(self._ends, i)
        return self.ranges[k][i - (self._ends[k - 1] if k else 0)]

    def __str__(self) -> str:
        return self.text

    def __repr__(self) -> str:
        return f"Seeds({self.text!r})"


def parse_seeds(text: str, option: str = "--seeds") -> Seeds:
    """``"7"``, ``"0-49"`` or ``"1,4,9-12"`` -> :class:`Seeds`, lazily (``0-100000000`` builds no
    list). Each seed in [0, :data:`MAX_SEED`], each range ascending, no seed twice; otherwise an
    :class:`InputError` saying which part is wrong."""
    if not isinstance(text, str) or not text.strip():
        raise InputError(f"{option}: expected N, A-B or a comma list, got {text!r}")
    ranges = []
    for part in text.split(","):
        bounds = part.split("-")
        try:
            if len(bounds) > 2:
                raise ValueError
            a, b = (checks.ascii_int(x, option) for x in (bounds[0], bounds[-1]))
        except ValueError:
            raise InputError(
                f"{option}: expected N, A-B or a comma list of non-negative integers, got {text!r} "
                f"(part {part!r})"
            ) from None
        for seed in (a, b):
            try:
                checks.world_seed(seed, option)
            except InputError:
                raise InputError(
                    f"{option}: seeds must lie in [0, {MAX_SEED}], got {part!r}"
                ) from None
        if a > b:
            raise InputError(
                f"{option}: the range {part!r} runs backwards; expected A-B with A <= B ({b}-{a}?)"
            )
        ranges.append(range(a, b + 1))
    order = sorted(ranges, key=lambda r: r.start)
    for r, q in zip(order, order[1:]):
        if q.start < r.stop:
            raise InputError(
                f"{option}: seed {q.start} is listed twice in {text!r}; expected each seed once"
            )
    return Seeds(ranges, text)


def default_folder(
    world: World, options: RunOptions, tag: str, root: str | os.PathLike = "runs",
    input_path: str | os.PathLike | None = None,
) -> Path:  # fmt: skip
    """``root/<tag>_<method>_<fidelity>``, or that name with ``-2``, ``-3``, …: the first such
    folder that is this run's (its ``run_key``) or no run's, claimed for it at once (created,
    with a marker made atomically), so two runs started together never share one. A folder of
    another run (its marker, or the ``metrics.json`` of a run from before markers, holds another
    ``run_key``) or holding ``input_path`` is passed over: a default folder is only ever
    rewritten by the same run, and never over its input."""
    key = run_key(world, options)
    base = f"{tag}_{options.method}_{options.fidelity}"
    for i in itertools.count(1):
        folder = Path(root) / (base if i == 1 else f"{base}-{i}")
        if input_path is not None and output_clash(folder, input_path):
            continue
        if _claim(folder, key):
            return folder
    raise AssertionError("unreachable")


def _owner(folder: Path, name: str) -> str | None:
    """The run_key in ``folder``'s marker (``name`` = :data:`CLAIM`) or ``metrics.json``; ``""``
    when the file is there but unreadable (another run's, or half written), ``None`` if absent."""
    try:
        text = (folder / name).read_text(encoding="utf-8")
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError):
        return ""
    if name == CLAIM:
        return text.strip()
    try:
        old = json.loads(text)
    except (ValueError, RecursionError):
        return ""
    return (old.get("run_key") or "") if isinstance(old, dict) else ""


def _claim(folder: Path, key: str) -> bool:
    """Whether ``folder`` is the run ``key``'s, claiming it if it is no run's yet."""
    finished = _owner(folder, "metrics.json")
    if finished not in (None, key):
        return False
    claimed = _owner(folder, CLAIM)
    if claimed is not None:
        return claimed == key
    ensure_writable_dir(folder, "--out")  # the default of --out
    try:
        fd = os.open(folder / CLAIM, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except FileExistsError:  # another run claimed it a moment ago
        return _owner(folder, CLAIM) == key
    except OSError as e:
        raise write_error(folder / CLAIM, e) from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(key + "\n")
    except OSError as e:
        raise write_error(folder / CLAIM, e) from None
    return True


def output_clash(folder: str | os.PathLike, input_path: str | os.PathLike) -> str | None:
    """The output file of :func:`save` in ``folder`` that is ``input_path`` itself, or ``None``."""
    src = Path(input_path)
    for name in OUTPUT_FILES:
        target = Path(folder) / name
        if same_file(target, src):
            return str(target)
    return None


@dataclass(frozen=True)
class Job:
    """One episode to run anywhere: the world is rebuilt from its recipe in the worker."""

    preset: str
    seed: int
    mission: Mission
    options: RunOptions
    tag: dict = field(default_factory=dict)  # carried into the row (e.g. the sweep's cell)
    kind: str = "plain"  # the scenario kind (:data:`mjlos.core.scenarios.KINDS`)

    def world(self) -> World:
        return scenario(self.kind, self.preset, self.seed, self.mission)[0]

    def episode_options(self) -> RunOptions:
        """The options with the kind's localisation noise."""
        noise = scenario_noise(self.kind)
        return dataclasses.replace(self.options, noise=noise) if noise else self.options


def run_job(job: Job) -> dict:
    """The metrics row of one job. A failure is recorded in the row's ``error`` (its cause), not
    raised, so a sweep goes on: an exception, or metrics that came out non-finite (NaN physics).
    The row carries the job's ``run_key`` either way."""
    key = None
    try:
        world = job.world()
        opts = job.episode_options()
        key = run_key(world, opts)
        row = run(world, opts).metrics
        bad = sorted(k for k, v in row.items() if isinstance(v, float) and not math.isfinite(v))
        if bad:
            row["error"] = f"non-finite metrics: {', '.join(bad)}"
    except Exception as e:
        row = {"seed": job.seed, "preset": job.preset, "method": job.options.method,
               "fidelity": job.options.fidelity, "run_key": key,
               "error": f"{type(e).__name__}: {e}"}  # fmt: skip
    return {**row, "mission": job.mission.name, "kind": job.kind, **job.tag}


def run_jobs(
    jobs: list[Job],
    n_jobs: int = 1,
    on_done: Callable | None = None,
    backend: str = "process",
    address: str | None = None,
) -> list[dict]:
    """Every job's row, in the jobs' order; ``n_jobs > 1`` runs them in a local process pool,
    ``backend="ray"`` as Ray tasks (:func:`mjlos.experiments.backends.imap_unordered`). ``on_done(row)`` is
    called as each finishes (in the order they finish)."""
    rows: list = [None] * len(jobs)
    for i, row in imap_unordered(run_job, jobs, n_jobs, backend, address):
        rows[i] = row
        if on_done is not None:
            on_done(row)
    return rows
