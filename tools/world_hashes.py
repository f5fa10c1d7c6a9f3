"""Every world of a fixed list of presets, configurations and seeds, by its sha256: the proof
that a change to the sampler draws the same worlds.

``python tools/world_hashes.py ROOT OUT.json [--compare REF.json]`` draws them with mjlos
imported from the checkout ``ROOT`` (sparse 0–199, dense 0–299, clutter 0–199, city 0–2,
canyon 0–4, and eight other configurations from 40 to 11 520 cylinders, two of them too full
for the first stream), writes ``{"preset:seed": digest}`` and, with ``--compare``, prints how
many differ from a reference written by another checkout.
"""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np


def _cases(WorldConfig, city_world_config) -> list[tuple[str, object, int]]:
    customs = {
        "elev": WorldConfig(n_obstacles=40, n_elevated=6),
        "clus_pos": WorldConfig(n_obstacles=45, min_gap=1.0, cluster=0.4),
        "tight": WorldConfig(n_obstacles=62, min_gap=3.0),
        "tight2": WorldConfig(n_obstacles=70, min_gap=1.0, r_min=3.0),
        "s180": city_world_config(180, 200.0), "s720": city_world_config(720, 400.0),
        "s2880": city_world_config(2880, 800.0), "s11520": city_world_config(11520, 1600.0),
    }  # fmt: skip
    seeds = {"sparse": 200, "dense": 300, "clutter": 200, "city": 3, "canyon": 5, "s180": 10,
             "s720": 5, "s2880": 3, "s11520": 1}  # fmt: skip
    out = [(p, p, s) for p in ("sparse", "dense", "clutter", "city", "canyon")
           for s in range(seeds[p])]  # fmt: skip
    return out + [(k, cfg, s) for k, cfg in customs.items() for s in range(seeds.get(k, 40))]


def main(argv: list[str]) -> int:
    root, out = str(Path(argv[0]).resolve()), argv[1]  # "." works too
    sys.path.insert(0, root)
    import mjlos.core.world as W
    from mjlos.experiments.scale import city_world_config

    assert W.__file__.startswith(root), f"mjlos imported from {W.__file__}, not {root}"
    res = {}
    for name, preset, seed in _cases(W.WorldConfig, city_world_config):
        try:
            w = W.sample_world(preset, seed)
        except Exception as e:  # a world that cannot be drawn is a result too
            res[f"{name}:{seed}"] = f"error {type(e).__name__}: {e}"
            continue
        o = w.obstacles
        flat = np.concatenate([o.centers.ravel(), o.radii, o.heights, [w.meta.get("attempt", -1)]])
        res[f"{name}:{seed}"] = hashlib.sha256(flat.tobytes()).hexdigest()
    with open(out, "w") as f:
        json.dump(res, f)
    if "--compare" in argv:
        with open(argv[argv.index("--compare") + 1]) as f:
            ref = json.load(f)
        bad = sorted(k for k in ref if ref[k] != res.get(k))
        print(f"{len(ref)} worlds, {len(bad)} differ", bad[:20])
        return 1 if bad else 0
    print(f"{len(res)} worlds written to {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
