"""The paper's experiments, ours beside its values: the library behind ``mjlos reproduce``.

Each ``tableN``/``fig6`` function runs the experiment on the paper's single-seed set-up (one
world, ``seed``) and, given ``seeds``, on many; it returns plain dicts (the tool prints them).
Every episode goes through :func:`mjlos.experiments.study.run`; Table 4 goes through the comparison sweep
(:func:`mjlos.experiments.compare.run_sweep`).

Where the paper leaves its set-up open, the choice made here is stated in the function's
docstring and in :data:`CHOICES` (printed with each table).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mjlos.core.config import TABLE2_ANCHORS, ControllerConfig
from mjlos.core.missions import MISSIONS, Mission
from mjlos.core.modulation import TABLE2_EIGENVALUES, anchor_designs, interpolate_eigenvalues
from mjlos.experiments import stats
from mjlos.experiments.compare import Sweep, run_sweep, summarize
from mjlos.experiments.methods import METHODS
from mjlos.experiments.metrics import angular_deviation, turning_points
from mjlos.experiments.study import RunOptions, run

__all__ = [
    "CHOICES",
    "PAPER_TABLE1",
    "PAPER_TABLE2_VELOCITY",
    "PAPER_TABLE4",
    "PAPER_TABLE5",
    "TABLE4_METHODS",
    "efficacy_config",
    "fig6",
    "table1",
    "table2",
    "table4",
    "table5",
]

# Table 1: (turn, step, position (m), v_init, v_mod (m/s), "reduction" %) per vehicle.
PAPER_TABLE1 = {
    "uav": [(1, 42, (23.5, 29.5, 21.7), 10.00, 5.84, 41.6), (2, 92, (25.3, 20.8, 21.9), 10.00, 6.12, 38.8),
            (3, 187, (45.1, 43.4, 22.0), 10.00, 7.20, 28.0), (4, 261, (61.4, 72.3, 21.3), 10.00, 6.05, 39.5),
            (5, 455, (78.2, 89.7, 21.5), 10.00, 5.71, 42.9), (6, 556, (94.6, 95.2, 20.8), 10.00, 9.86, 1.4)],
    "ugv": [(1, 439, (24.8, 32.1, 0.0), 8.00, 8.12, 1.5), (2, 512, (42.2, 43.8, 0.0), 8.00, 9.05, 13.1),
            (3, 616, (50.9, 58.5, 0.0), 8.00, 9.56, 19.5), (4, 787, (62.0, 74.8, 0.0), 8.00, 6.71, 16.1),
            (5, 921, (78.5, 89.9, 0.0), 8.00, 6.69, 16.4), (6, 1160, (85.0, 89.5, 0.0), 8.00, 8.23, 2.9)],
}  # fmt: skip
# Table 2's velocity columns at the anchors: UAV (v_x, v_y, v_z), UGV (v_x, v_y) [m/s].
PAPER_TABLE2_VELOCITY = np.array(
    [[3.18, 0.00, -0.03, 2.30, 0.00], [3.75, -0.46, -0.03, 2.78, -0.07], [3.60, -0.35, -0.07, 2.65, -0.04],
     [3.34, -0.19, -0.12, 2.43, 0.00], [3.26, -0.13, -0.19, 2.34, 0.00]]
)  # fmt: skip
# Table 4 (i7-12700H): T_exec [s], step [ms], C_m [ms/m], path [m], smoothness UAV/UGV [deg], steps.
PAPER_TABLE4 = {
    "proposed": (1.75, 3.79, 6.36, 275.22, 0.31, 0.53, 462),
    "apf": (5.18, 4.32, 18.07, 286.73, 6.07, 1.24, 1200),
    "dwa": (17.10, 4.39, 57.82, 295.76, 0.31, 0.89, 3894),
    "vo": (235.33, 164.68, 902.03, 260.89, 0.27, 0.51, 1428),
}
TABLE4_COLUMNS = ("exec_time_s", "step_ms", "cost_ms_per_m", "path_m", "smooth_uav_deg",
                  "smooth_ugv_deg", "steps")  # fmt: skip
TABLE4_METHODS = {"proposed": "Proposed", "apf": "APF-LOS", "dwa": "DWA-LOS", "vo": "VO-LOS"}
# Table 5: mean and P95 step time [ms] for N_a/2, N_a, 2 N_a anchors (N_a = 5).
PAPER_TABLE5 = {"N_a/2": (2.976, 3.412), "N_a": (3.790, 4.471), "2N_a": (6.581, 7.765)}
TABLE5_ANCHORS = {"N_a/2": 3, "N_a": 5, "2N_a": 10}

CHOICES = {
    "world": "the paper's worlds are not published: dense preset (N = 45), seed 0 is 'the paper's single seed'",
    "table1": "efficacy set-up: mission forward, centroid reference (c_u = c_v = 1), nominal fields and "
    "commands both saturated at 10 / 8 m/s (the paper's v_init is the saturated nominal speed; its UGV "
    "v_mod above 8 m/s contradicts its own output limit, which is kept here); turning points: the 6 largest "
    "peaks (>= 15 steps apart) of the angle between the field f_k and the command v_k, smoothed over 5 steps",
    "table2": "the paper's velocity columns come from states it does not give; ours apply M(anchor) to the "
    "nominal field at cruise speed (2.5 / 2.0 m/s) along the goal direction e_1",
    "table4": "mission fig7 (5 m ahead, d_d = 20 m: Section 3.4's d_d and the UAV ahead), speed limits "
    "4 / 3 m/s, kinematic rollout; methods not registered are reported as missing",
    "table5": "N_a = 5; N_a/2 rounded up to 3; the three anchor sets are evenly spaced on [0, 0.99] except "
    "N_a = Table 2's, all with the eq. 35 designs (table2 designs need Table 2's five anchors), so the code "
    "path is the same; step time from closed-loop rollouts (mission fig7)",
}


def _world(mission: Mission, preset: str, seed: int):
    return mission.world(preset, seed)


# --- Table 1 ------------------------------------------------------------------------------------
def efficacy_config(mission: Mission | None = None) -> ControllerConfig:
    """Section 3.1's set-up: centroid reference, speeds saturated at 10 (UAV) and 8 (UGV) m/s,
    both the nominal fields (the paper's v_init) and the commands."""
    m = mission if mission is not None else MISSIONS["forward"]
    return dataclasses.replace(m.config(), reference="centroid", cruise_u=10.0, cruise_v=8.0,
                               v_max_u=10.0, v_max_v=8.0)  # fmt: skip


def turns_of(traj, vehicle: str, n: int = 6) -> list[dict]:
    """The turning points of one vehicle (``"u"``/``"v"``) of a trajectory and the modulation there.

    A turning point is one of the ``n`` largest peaks of the angular deviation between the
    vehicle's field ``f_k`` (before modulation) and its command ``v_k`` (after the LOS and
    obstacle modulations and the saturation), smoothed over 5 steps, at least 15 steps apart
    (:func:`mjlos.experiments.metrics.turning_points`). At each: the step, the position, ``v_init =
    ‖f_k‖``, ``v_mod = ‖v_k‖``, the signed change ``(v_mod − v_init)/v_init`` (the paper prints
    its magnitude as "reduction"), the deviation angle, and ``‖M_k^LOS f_k‖/‖f_k‖``, the share
    of the change made by the LOS modulation alone.
    """
    a = {f"{k}_{vehicle}": getattr(traj, f"{k}_{vehicle}") for k in ("f", "v", "m")}
    a[f"x_{vehicle}"] = getattr(traj, f"x_{vehicle}")
    rows = []
    dev = angular_deviation(a, vehicle)
    for k in turning_points(a, vehicle, n):
        f, v, m = a[f"f_{vehicle}"][k], a[f"v_{vehicle}"][k], a[f"m_{vehicle}"][k]
        nf = float(np.linalg.norm(f))
        rows.append({
            "step": int(k), "position": np.round(a[f"x_{vehicle}"][k], 2).tolist(), "v_init": nf,
            "v_mod": float(np.linalg.norm(v)),
            "change_pct": 100 * (float(np.linalg.norm(v)) / nf - 1) if nf > 0 else None,
            "deviation_deg": float(dev[k]),
            "los_gain": float(np.linalg.norm(m @ f)) / nf if nf > 0 else None,
        })  # fmt: skip
    return rows


def table1(seed: int = 0, seeds=None, preset: str = "dense", max_steps: int = 4000) -> dict:
    """Velocity modulation at the turning points, UAV and UGV (the paper's Table 1), in the
    efficacy set-up (:func:`efficacy_config`). With ``seeds``: the change in speed at every
    turning point of every seed, mean with its t-interval, and the share of decelerating turns."""
    mission = MISSIONS["forward"]
    opts = RunOptions(fidelity="rollout", max_steps=max_steps, config=efficacy_config(mission))

    def episode(s):
        ep = run(_world(mission, preset, s), opts)
        return ep, {"uav": turns_of(ep.trajectory, "u"), "ugv": turns_of(ep.trajectory, "v")}

    ep, turns = episode(seed)
    out = {"setup": {"preset": preset, "seed": seed, "choice": CHOICES["table1"]},
           "single": {"turns": turns, "steps": ep.metrics["steps"], "reached": ep.metrics["reached"],
                      "collisions": ep.metrics["collisions"]},
           "paper": PAPER_TABLE1}  # fmt: skip
    paper = {
        v: {"mean_change_pct": float(np.mean([_signed(r) for r in rows])),
            "decelerating": sum(r[4] < r[3] for r in rows) / len(rows)}
        for v, rows in PAPER_TABLE1.items()
    }  # fmt: skip
    out["paper_summary"] = paper
    if seeds is not None:
        pooled: dict = {"uav": [], "ugv": []}
        for s in seeds:
            for v, rows in episode(s)[1].items():
                pooled[v] += [r["change_pct"] for r in rows if r["change_pct"] is not None]
        out["many"] = {
            v: {"turns": len(c), "seeds": len(seeds), "change_pct": stats.mean_ci(c)._asdict(),
                "decelerating": stats.wilson_ci(sum(x < 0 for x in c), len(c))._asdict()}
            for v, c in pooled.items()
        }  # fmt: skip
    return out


def _signed(row) -> float:
    """The paper's change in speed with its sign (it prints the magnitude)."""
    return 100 * (row[4] / row[3] - 1)


# --- Table 2 ------------------------------------------------------------------------------------
def table2(seeds=None, preset: str = "dense", window: float = 0.025) -> dict:
    """The eigenvalues at the anchors (eq. 38, the ``table2`` design) beside Table 2, and the
    velocity each gives to the nominal field at cruise speed along the goal direction. With
    ``seeds``: the closed-loop steps whose Φ̄ lies within ``window`` of an anchor (default
    mission), their count and mean speeds (t-intervals over those steps)."""
    cfg = ControllerConfig()
    anchors = np.array(TABLE2_ANCHORS)
    lam = interpolate_eigenvalues(
        anchors, cfg.anchors, anchor_designs(cfg), cfg.eta, cfg.delta_lambda
    )
    rows = []
    for a, ours, paper, pv in zip(anchors, lam, TABLE2_EIGENVALUES, PAPER_TABLE2_VELOCITY):
        rows.append({"phi_bar": float(a), "lambda": ours.tolist(), "paper_lambda": paper.tolist(),
                     "v_uav": [ours[0] * cfg.cruise_u, 0.0, 0.0], "v_ugv": [ours[3] * cfg.cruise_v, 0.0],
                     "paper_v_uav": pv[:3].tolist(), "paper_v_ugv": pv[3:].tolist()})  # fmt: skip
    out = {"rows": rows, "max_abs_diff": float(np.abs(lam - TABLE2_EIGENVALUES).max()),
           "choice": CHOICES["table2"]}  # fmt: skip
    if seeds is not None:
        mission = MISSIONS["forward"]
        opts = RunOptions(fidelity="rollout", config=mission.config())
        phi, su, sv = [], [], []
        for s in seeds:
            tr = run(_world(mission, preset, s), opts).trajectory
            phi.append(tr.phi_bar)
            su.append(np.linalg.norm(tr.v_u, axis=1))
            sv.append(np.linalg.norm(tr.v_v, axis=1))
        phi, su, sv = (np.concatenate(x) for x in (phi, su, sv))
        many = []
        for a in anchors:
            near = np.abs(phi - a) <= window
            many.append({"phi_bar": float(a), "steps": int(near.sum()),
                         "speed_uav": stats.mean_ci(su[near])._asdict(),
                         "speed_ugv": stats.mean_ci(sv[near])._asdict()})  # fmt: skip
        out["many"] = {"seeds": len(seeds), "window": window, "rows": many}
    return out


# --- Table 4 ------------------------------------------------------------------------------------
def table4(
    out: str | Path,
    seed: int = 0,
    seeds=None,
    preset: str = "dense",
    fidelity: str = "rollout",
    n_jobs: int = 1,
    backend: str = "process",
    max_steps: int = 4000,
) -> dict:
    """Table 4's columns for the proposed method and the baselines that are registered, beside
    the paper's, on the single seed and (with ``seeds``) over many (mean and 95 % t-interval).
    The runs go through the comparison sweep in ``out`` (resumable)."""
    mission = MISSIONS["fig7"]
    methods = tuple(m for m in TABLE4_METHODS if m in METHODS)
    res = {"methods": methods, "missing": [m for m in TABLE4_METHODS if m not in METHODS],
           "paper": PAPER_TABLE4, "columns": TABLE4_COLUMNS, "choice": CHOICES["table4"]}  # fmt: skip
    for label, ss in (("single", (seed,)), ("many", tuple(seeds) if seeds is not None else None)):
        if ss is None:
            continue
        sweep = Sweep(preset=preset, seeds=ss, methods=methods, mission=mission, fidelity=fidelity,
                      max_steps=max_steps)  # fmt: skip
        rows = run_sweep(sweep, out, n_jobs, backend).rows
        summ = summarize(rows, sweep)
        res[label] = {m: {c: e["columns"][c] for c in (*TABLE4_COLUMNS, "success", "collided", "los_exact")}
                      for m, e in summ["methods"].items()}  # fmt: skip
    return res


# --- Table 5 ------------------------------------------------------------------------------------
def anchor_config(n: int, base: ControllerConfig | None = None) -> ControllerConfig:
    """The eq. 35 design on ``n`` anchors: Table 2's five for ``n = 5``, else evenly spaced on
    [0, 0.99]."""
    a = TABLE2_ANCHORS if n == 5 else tuple(float(x) for x in np.round(np.linspace(0, 0.99, n), 4))
    base = base if base is not None else ControllerConfig()
    return dataclasses.replace(base, eigen_design="eq35", anchors=a)


def table5(seed: int = 0, seeds=None, preset: str = "dense", repeat: int = 3) -> dict:
    """Step time (mean and P95 per episode) against the number of anchors N_a/2, N_a, 2 N_a, in
    closed-loop rollouts of mission fig7, without the first step, whose time (it plans the
    rover's route) is reported apart (``first_ms``). Single seed: the episode ``repeat`` times
    per anchor count, alternating, the fastest (lowest mean) kept. Many seeds: one episode per
    seed and count, mean and t-interval over seeds, and the paired ratio against N_a."""
    mission = MISSIONS["fig7"]
    opts = {k: RunOptions(fidelity="rollout", config=anchor_config(n, mission.config()))
            for k, n in TABLE5_ANCHORS.items()}  # fmt: skip

    def times(s: int, k: str) -> tuple[float, float, float]:
        ct = 1e3 * np.asarray(
            run(_world(mission, preset, s), opts[k]).trajectory.diagnostics["compute_time"]
        )
        ct = ct[np.isfinite(ct)]  # the last state has no step
        return float(np.mean(ct[1:])), float(np.percentile(ct[1:], 95)), float(ct[0])

    single: dict = {}
    for _ in range(repeat):
        for k in TABLE5_ANCHORS:
            t = times(seed, k)
            if k not in single or t[0] < single[k][0]:
                single[k] = t
    out = {"anchors": TABLE5_ANCHORS, "paper": PAPER_TABLE5, "choice": CHOICES["table5"],
           "single": {k: {"mean_ms": v[0], "p95_ms": v[1], "first_ms": v[2]}
                      for k, v in single.items()}}  # fmt: skip
    if seeds is not None:
        per = {k: [] for k in TABLE5_ANCHORS}
        for s in seeds:
            for k in TABLE5_ANCHORS:
                per[k].append(times(s, k))
        ref = np.array([t[0] for t in per["N_a"]])
        out["many"] = {
            k: {"mean_ms": stats.mean_ci([t[0] for t in v])._asdict(),
                "p95_ms": stats.mean_ci([t[1] for t in v])._asdict(),
                "ratio_to_N_a": stats.mean_ci(np.array([t[0] for t in v]) / ref)._asdict()}
            for k, v in per.items()
        }  # fmt: skip
    return out


# --- Fig. 6 -------------------------------------------------------------------------------------
def fig6(seed: int = 0, seeds=None, preset: str = "dense") -> dict:
    """Fig. 6's data: the closed-loop steps (``phi_bar``, ``eig_u``, ``eig_v``) of the seed (or of
    every seed of ``seeds``), to be drawn over eq. 38 with Table 2 as markers
    (:func:`mjlos.viz.figures.eigen_figure`; ``mjlos reproduce fig6`` draws it)."""
    mission = MISSIONS["forward"]
    opts = RunOptions(fidelity="rollout", config=mission.config())
    cols: dict = {"phi_bar": [], "eig_u": [], "eig_v": []}
    for s in seeds if seeds is not None else (seed,):
        tr = run(_world(mission, preset, s), opts).trajectory
        for k in cols:
            cols[k].append(getattr(tr, k))
    arrays = {k: np.concatenate(v) for k, v in cols.items()}
    return {"arrays": arrays, "steps": len(arrays["phi_bar"]),
            "phi_bar_max": float(arrays["phi_bar"].max()), "table2": table2()["max_abs_diff"]}  # fmt: skip
