"""A trained reference on the levels: Augmented Random Search, in numpy (issue 20).

ARS (Mania, Guy & Recht 2018, "Simple random search of static linear policies is competitive for
reinforcement learning", its V2-t variant): a linear policy on normalised features, improved by
the returns of ``directions`` random perturbations tried with both signs, the ``top`` best
directions kept, the step divided by the spread of their returns; the features' running mean
and standard deviation are updated from every state visited. It needs nothing beyond numpy
(no deep-learning stack to install) and is a known baseline on MuJoCo's locomotion tasks.

Two policies act in the normalised action box ``[-1, 1]^5`` of the task:

- **learned**: ``a = clip(W f̃)``, from ``W = 0`` (standing still);
- **residual**: ``a = clip(a_ctrl + k · clip(W f̃))`` on top of the modulation controller's
  own command ``a_ctrl`` (:meth:`mjlos.tasks.plants.ControllerPolicy.for_env`); ``W = 0`` is the
  controller. Per vehicle, ``k`` is ``scale`` (0.5) times that vehicle's commanded speed, so the
  residual can bend the command and change its speed by up to half but never stop or reverse
  it, faded out within ``fade_radius`` of the vehicle's goal (its distance over the radius),
  where the controller finishes alone. (An additive residual of fixed reach learned to hover a
  metre off the goal on 1 evaluation world in 20; faded, to collide on 3 in 20 (level 0); with
  half the reach, to stall on 4 in 20 (level 1).)

``f̃ = (f − μ) / σ`` with :func:`features`. What ARS maximises (:func:`objective`): the task's
reward summed over the episode, with reaching both goals counted as full reward for the steps
left plus ``success_bonus`` (by default a whole training episode's worth, ``train_steps``: the
task's reward near the goal is almost 1 per step and reaching ends the episode, so without the
bonus hovering a metre off the goal pays as much as reaching it; a first residual policy
learned exactly that, and with a bonus of 200 one still hovered on 1 world in 20), minus
``cost_weight`` per step with a cost (contact, LOS blocked, separation: a fixed Lagrange
multiplier, 10 by default); a training episode ends at its first contact (``stop_on_collision``: pushing
against a cylinder for the rest of an episode would cost more than standing still ever does,
and the learner would learn to stand still); the evaluation runs the task as it is. The best
policy seen, scored every ``eval_every`` iterations on the training worlds, is kept; the weight
``W = 0`` (for the residual: the controller itself) is among those scored, so the residual
policy is never worse than the controller *on the training worlds*. The reference table is
measured on other worlds.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import math
import time
from dataclasses import dataclass

import numpy as np

from mjlos.errors import InputError

__all__ = [
    "ARSConfig",
    "LinearPolicy",
    "evaluate",
    "features",
    "objective",
    "rollout",
    "train",
]

N_FEATURES = 3 + 3 + 3 + 3 + 2 + 3 + 2 * 5 * 4
POLICIES = ("random", "controller", "learned", "residual")


def features(obs: dict) -> np.ndarray:
    """The policy's inputs from one observation (:data:`N_FEATURES` numbers): both goals and
    the UAV relative to their vehicles (the link), both velocities (the rover's planar), Φ̄,
    Δ_LOS^min capped at 50 m, the ray's verdict, and the 5 nearest obstacles of each vehicle
    (relative position and radius)."""
    x_u, x_v = obs["uav_position"], obs["rover_position"]
    return np.concatenate(
        [
            obs["goal_uav"] - x_u,
            obs["goal_ugv"] - x_v,
            x_u - x_v,
            obs["uav_velocity"],
            obs["rover_velocity"][:2],
            obs["los_phi_bar"],
            np.minimum(obs["los_delta_min"], 50.0),
            obs["los_ray_clear"],
            obs["obstacles_near_uav"][:, :4].ravel(),
            obs["obstacles_near_rover"][:, :4].ravel(),
        ]
    )


@dataclass
class LinearPolicy:
    """``W f̃`` in the normalised action box, alone or as a residual on the controller."""

    weights: np.ndarray  # (5, N_FEATURES)
    mean: np.ndarray
    std: np.ndarray
    residual: bool = False
    scale: float = 0.5  # the residual's reach: this share of the controller's own speed
    fade_radius: float = 5.0  # m: each vehicle's residual fades out this near its goal

    @classmethod
    def zero(cls, residual: bool = False, scale: float = 0.5) -> LinearPolicy:
        return cls(np.zeros((5, N_FEATURES)), np.zeros(N_FEATURES), np.ones(N_FEATURES),
                   residual, scale)  # fmt: skip

    def act(self, feat: np.ndarray, base: np.ndarray | None) -> np.ndarray:
        u = self.weights @ ((feat - self.mean) / self.std)
        if not self.residual:
            return np.clip(u, -1.0, 1.0)
        # each vehicle's residual: at most `scale` times its own command's speed, faded near its
        # goal (features 0-2 and 3-5: the goal relative to the vehicle)
        r = np.clip(u, -1.0, 1.0)
        ku = self.scale * min(1.0, math.hypot(*feat[0:3]) / self.fade_radius)
        kv = self.scale * min(1.0, math.hypot(*feat[3:6]) / self.fade_radius)
        ku *= math.hypot(*base[0:3]) / math.sqrt(3.0)  # |r| <= sqrt(3) on three axes
        kv *= math.hypot(*base[3:5]) / math.sqrt(2.0)
        return np.clip(base + np.array([ku, ku, ku, kv, kv]) * r, -1.0, 1.0)

    def to_json(self) -> dict:
        return {k: v.tolist() if isinstance(v, np.ndarray) else v
                for k, v in dataclasses.asdict(self).items()}  # fmt: skip

    @classmethod
    def from_json(cls, d: dict) -> LinearPolicy:
        return cls(**{k: np.asarray(v) if isinstance(v, list) else v for k, v in d.items()})


@dataclass(frozen=True)
class ARSConfig:
    """ARS's settings (Mania et al.'s names: N directions, b top, ν noise, α step)."""

    level: str = "level0_kinematic"
    iterations: int = 20
    directions: int = 8  # N
    top: int = 4  # b
    noise: float = 0.03  # ν
    step: float = 0.02  # α
    train_seeds: tuple[int, ...] = tuple(range(100, 108))  # the worlds trained on
    train_steps: int = 1500  # each training episode's limit
    cost_weight: float = 10.0
    success_bonus: float | None = None  # on top of the steps left; None: train_steps
    stop_on_collision: bool = True  # a training episode ends at its first contact
    scale: float = 0.5  # the residual's reach, a share of the controller's speed
    eval_every: int = 5  # score the current policy on every training world this often
    jobs: int = 2
    seed: int = 0

    def __post_init__(self):
        for name in ("iterations", "directions", "top", "train_steps", "eval_every", "jobs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise InputError(f"{name}: expected a positive integer, got {v!r}")
        if self.top > self.directions:
            raise InputError(
                f"top: expected at most directions ({self.directions}), got {self.top}"
            )
        for name in ("noise", "step", "scale"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and 0.0 < v < math.inf):
                raise InputError(f"{name}: expected a positive number, got {v!r}")
        if self.success_bonus is not None and not 0.0 <= self.success_bonus < math.inf:
            raise InputError(f"success_bonus: expected a number >= 0, got {self.success_bonus!r}")
        if not self.train_seeds:
            raise InputError("train_seeds: expected at least one world seed")

    @property
    def bonus(self) -> float:
        """The success bonus in use (``train_steps`` unless set)."""
        return float(self.train_steps if self.success_bonus is None else self.success_bonus)


def objective(m: dict, max_steps: int, cost_weight: float, success_bonus: float = 0.0) -> float:
    """What ARS maximises for an episode's measures ``m`` (module doc)."""
    bonus = (max_steps - m["steps"] + success_bonus) if m["success"] else 0.0
    return m["return"] + bonus - cost_weight * m["cost"]


# --- episodes, in a worker process that keeps one environment per task name --------------------
_ENVS: dict = {}


def _env(name: str, seed: int, max_steps: int):
    """The dm_env task ``name`` on world ``seed``, normalised actions, this episode limit."""
    from mjlos.tasks import load
    from mjlos.tasks.registry import REGISTRY

    env = _ENVS.get(name)
    if env is None:
        env = _ENVS[name] = load(name, seed=seed, normalize_actions=True)
    if env.task.world_seed != seed:
        env.use_world(REGISTRY[name].world(seed), seed)
    env.set_step_limit(max_steps)
    return env


def rollout(name: str, seed: int, policy, max_steps: int, rng_seed: int = 0,
            stop_on_collision: bool = False) -> dict:  # fmt: skip
    """One episode of ``policy`` (a :class:`LinearPolicy`, ``"random"`` or ``"controller"``)
    on world ``seed`` of task ``name`` (ended at the first contact with ``stop_on_collision``):
    its return, cost, LOS (the ray's), success and steps, and the sums of the features visited
    (for the running statistics)."""
    from mjlos.tasks.plants import ControllerPolicy

    env = _env(name, seed, max_steps)
    env.task.stop_on_collision = stop_on_collision
    limits = np.array([*[env.task.speed_limits[0]] * 3, *[env.task.speed_limits[1]] * 2])
    ctrl = None
    if policy == "controller" or getattr(policy, "residual", False):
        ctrl = ControllerPolicy.for_env(env)
    rng = np.random.default_rng(rng_seed)
    ts = env.reset()
    ret = cost = clear = 0.0
    steps = 0
    fsum = np.zeros(N_FEATURES)
    fsq = np.zeros(N_FEATURES)
    learner = isinstance(policy, LinearPolicy)
    while not ts.last():
        if learner:  # its inputs, and their running statistics
            f = features(ts.observation)
            fsum += f
            fsq += f * f
        base = None if ctrl is None else ctrl(ts) / limits
        if policy == "random":
            a = rng.uniform(-1.0, 1.0, 5)
        elif policy == "controller":
            a = base
        else:
            a = policy.act(f, base)
        ts = env.step(a)
        steps += 1
        ret += ts.reward
        cost += env.task.cost
        clear += bool(env.task.ray_clear)
    return {
        "return": ret,
        "cost": cost,
        "los": clear / max(steps, 1),
        "success": bool(env.task.reached()),
        "steps": steps,
        "fsum": fsum,
        "fsq": fsq,
    }


def _job(args):
    return rollout(*args)


def _pool(jobs: int):
    return concurrent.futures.ProcessPoolExecutor(jobs) if jobs > 1 else None


def _map(pool, items):
    return list(pool.map(_job, items)) if pool is not None else [_job(a) for a in items]


def evaluate(name: str, policy, seeds, max_steps: int, pool=None) -> list[dict]:
    """``policy`` on every world of ``seeds`` (the task's limit ``max_steps``), one row each."""
    rows = _map(pool, [(name, s, policy, max_steps, s) for s in seeds])
    return [{k: v for k, v in r.items() if k not in ("fsum", "fsq")} | {"seed": s}
            for r, s in zip(rows, seeds)]  # fmt: skip


def train(cfg: ARSConfig, residual: bool, log=print) -> tuple[LinearPolicy, list[dict]]:
    """ARS V2-t on ``cfg.level`` (module doc): the best policy scored on the training worlds,
    and the history (one row per iteration: the mean objective of the rollouts, the score)."""
    rng = np.random.default_rng(cfg.seed)
    pol = LinearPolicy.zero(residual, cfg.scale)
    n, s1, s2 = 0, np.zeros(N_FEATURES), np.zeros(N_FEATURES)  # visited states, Σf, Σf²
    history: list[dict] = []
    seeds = list(cfg.train_seeds)
    stop = cfg.stop_on_collision

    def absorb(rows) -> None:  # the running statistics of the features (ARS V2)
        nonlocal n, s1, s2
        for x in rows:
            n += x["steps"]
            s1 = s1 + x["fsum"]
            s2 = s2 + x["fsq"]

    def normalised(p: LinearPolicy) -> LinearPolicy:
        mean = s1 / n
        std = np.sqrt(np.maximum(s2 / n - mean * mean, 0.0))
        std[std < 1e-6] = 1.0  # a feature that has not varied yet passes unscaled
        return dataclasses.replace(p, mean=mean, std=std)

    def score(p: LinearPolicy) -> float:
        rows = _map(pool, [(cfg.level, s, p, cfg.train_steps, s, stop) for s in seeds])
        absorb(rows)
        return float(
            np.mean([objective(r, cfg.train_steps, cfg.cost_weight, cfg.bonus) for r in rows])
        )

    with _pool(cfg.jobs) or contextlib.nullcontext() as pool:
        best_score = score(pol)  # W = 0: its states give the first feature statistics
        pol = best = normalised(pol)
        log(f"  iteration 0: score {best_score:.1f} (W = 0)")
        for it in range(1, cfg.iterations + 1):
            t0 = time.perf_counter()
            delta = rng.standard_normal((cfg.directions, *pol.weights.shape))
            worlds = rng.choice(seeds, cfg.directions)
            items = []
            for k in range(cfg.directions):
                for sign in (1.0, -1.0):
                    p = dataclasses.replace(pol, weights=pol.weights + sign * cfg.noise * delta[k])
                    items.append((cfg.level, int(worlds[k]), p, cfg.train_steps, it, stop))
            rows = _map(pool, items)
            r = np.array([objective(x, cfg.train_steps, cfg.cost_weight, cfg.bonus) for x in rows])
            r = r.reshape(cfg.directions, 2)
            order = np.argsort(-r.max(axis=1))[: cfg.top]
            sigma = float(np.std(r[order])) or 1.0
            step = (r[order, 0] - r[order, 1]) @ delta[order].reshape(cfg.top, -1)
            w = pol.weights + cfg.step / (cfg.top * sigma) * step.reshape(pol.weights.shape)
            absorb(rows)
            pol = normalised(dataclasses.replace(pol, weights=w))
            row = {"iteration": it, "mean_objective": float(r.mean()),
                   "wall_s": time.perf_counter() - t0}  # fmt: skip
            if it % cfg.eval_every == 0 or it == cfg.iterations:
                row["score"] = score(pol)
                if row["score"] > best_score:
                    best, best_score = pol, row["score"]
            history.append(row)
            shown = f", score {row['score']:.1f}" if "score" in row else ""
            log(f"  iteration {it}: mean objective {row['mean_objective']:.1f}{shown} "
                f"({row['wall_s']:.1f} s)")  # fmt: skip
    return best, history
