"""``mjlos eigen``: the interpolated eigenvalues (eq. 38) at Φ̄ ∈ Table 2's anchors, beside Table 2."""

from __future__ import annotations

import argparse
import json

import numpy as np

from mjlos.core.config import TABLE2_ANCHORS, ControllerConfig
from mjlos.core.modulation import TABLE2_EIGENVALUES, anchor_designs, interpolate_eigenvalues
from mjlos.errors import InputError

NAMES = ("lambda_u1", "lambda_u2", "lambda_u3", "lambda_v1", "lambda_v2")


def parse(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="mjlos eigen", description=__doc__)
    p.add_argument(
        "--design",
        choices=("table2", "eq35"),
        default="table2",
        help="anchor design (default table2)",
    )
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--plot", metavar="FILE", help="also draw λ against Φ̄ (Fig. 6), .png or .svg")
    args = p.parse_args(argv)
    if args.plot is not None and not args.plot.lower().endswith((".png", ".svg", ".pdf")):
        raise InputError(f"--plot: expected a .png, .svg or .pdf file, got {args.plot!r}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse(argv)
    cfg = ControllerConfig(eigen_design=args.design)
    lam = interpolate_eigenvalues(
        np.array(TABLE2_ANCHORS), cfg.anchors, anchor_designs(cfg), cfg.eta, cfg.delta_lambda
    )
    diff = lam - TABLE2_EIGENVALUES
    if args.plot is not None:
        from mjlos.viz.figures import eigen_figure, save_figure

        save_figure(eigen_figure(config=cfg), args.plot)
        print(f"wrote {args.plot}")
    if args.json:
        rows = [
            {
                "phi_bar": a,
                "mjlos": dict(zip(NAMES, map(float, m))),
                "table2": dict(zip(NAMES, map(float, t))),
            }
            for a, m, t in zip(TABLE2_ANCHORS, lam, TABLE2_EIGENVALUES)
        ]
        print(
            json.dumps(
                {"design": args.design, "rows": rows, "max_abs_diff": float(np.abs(diff).max())},
                indent=1,
            )
        )
        return 0
    print(f"eigenvalues at the Table 2 anchors, design={args.design}  (mjlos | paper Table 2)")
    print("Φ̄      " + "  ".join(f"{n[7:]:>13}" for n in NAMES))
    for a, m, t in zip(TABLE2_ANCHORS, lam, TABLE2_EIGENVALUES):
        print(f"{a:<6} " + "  ".join(f"{x:6.3f} | {y:4.2f}" for x, y in zip(m, t)))
    print(f"max |mjlos − Table 2| = {np.abs(diff).max():.2e}")
    return 0
