"""``mjlos`` command line: one subcommand per tool, each a module with ``main(argv) -> int``."""

from __future__ import annotations

import errno
import importlib
import os
import sys

from mjlos.errors import InputError

# OSErrors that are the machine's state, not a bug: reported in one line like bad input.
_ENVIRONMENT_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG, errno.EIO}

COMMANDS = {
    "run": (
        "mjlos.tools.run",
        "an episode or a seed study: MuJoCo (dm_control task, LOS by mj_ray) or rollout",
    ),
    "tradeoff": (
        "mjlos.tools.tradeoff",
        "reconnaissance against connectivity: lead x altitude, reached, LOS, lead, steps",
    ),
    "view": (
        "mjlos.tools.view",
        "the dm_control viewer on a task, driven by the controller policy",
    ),
    "rollout": (
        "mjlos.tools.rollout",
        "mjlos run --fidelity rollout: the pure kinematic rollout, no MuJoCo",
    ),
    "compare": (
        "mjlos.tools.compare",
        "methods x seeds: one row per run, summary with 95 % CIs, paired against proposed",
    ),
    "reproduce": (
        "mjlos.tools.reproduce",
        "the paper's table1 | table2 | table4 | table5 | fig6, ours beside its values",
    ),
    "eigen": (
        "mjlos.tools.eigen",
        "interpolated eigenvalues at the Table 2 anchors beside the paper",
    ),
    "vehicles": (
        "mjlos.tools.vehicles",
        "how both vehicles follow velocity commands, both fidelities",
    ),
    "rejudge": (
        "mjlos.tools.rejudge",
        "a comparison's runs judged again from their trajectories: LOS by mj_ray, sampled hulls",
    ),
    "raycheck": (
        "mjlos.tools.raycheck",
        "mj_ray vs the exact segment test; the soft-min metric's confusion matrix",
    ),
    "replay": (
        "mjlos.tools.replay",
        "a finished run into a Rerun recording (.rrd), no re-simulation",
    ),
    "video": (
        "mjlos.tools.video",
        "a finished run rendered offscreen to H.264 mp4 (or a step as PNG)",
    ),
    "figure": ("mjlos.tools.figure", "topview | timeseries | eigen figure of a finished run"),
    "soak": (
        "mjlos.tools.soak",
        "many random seeds across presets and scenario kinds: crashes, failures, LOS",
    ),
    "bound": (
        "mjlos.tools.bound",
        "what a canyon world allows: the single-link and two-hop LOS bounds along its route",
    ),
    "tasks": (
        "mjlos.tools.tasks",
        "the task registry: the README's table of tasks, or every task's names and views",
    ),
    "train": (
        "mjlos.tools.train",
        "the trained reference on the levels: ARS, learned and residual, beside the controller",
    ),
    "relay": (
        "mjlos.tools.relay",
        "the relay chain against the single link (and the midpoint relay) on canyon seeds",
    ),
    "costs": (
        "mjlos.tools.costs",
        "what the abuse guards cost here: a resume's row check, a journal append, 10 000 obstacles",
    ),
    "dips": (
        "mjlos.tools.dips",
        "why the UAV's lead dips under half its target, stretch by stretch",
    ),
    "bench": ("mjlos.tools.bench", "what the controller step and an episode cost, side by side"),
    "params": (
        "mjlos.tools.params",
        "the controller's parameters, generated from their declarations",
    ),
    "spread": (
        "mjlos.tools.spread",
        "in how many source files each config field's name is written",
    ),
}


def _usage() -> str:
    lines = [
        "usage: mjlos COMMAND [options]   (mjlos COMMAND --help for a command's options)",
        "",
        "commands:",
    ]
    lines += [f"  {name:<9} {doc}" for name, (_, doc) in COMMANDS.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print(_usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(
            f"mjlos: unknown command {name!r}; expected one of {', '.join(COMMANDS)}",
            file=sys.stderr,
        )
        return 2
    # The tool (and numba, MuJoCo) are imported in here, so Ctrl-C while they load is caught too.
    try:
        module = importlib.import_module(COMMANDS[name][0])
        return int(module.main(rest))
    except InputError as e:
        print(f"mjlos {name}: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mjlos {name}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `mjlos ... | head`: the reader left; stop quietly
        _silence_stdout()
        return 141
    except OSError as e:
        if e.errno not in _ENVIRONMENT_ERRNOS:
            raise
        where = f"{e.filename}: " if e.filename else ""
        print(f"mjlos {name}: error: {where}{e.strerror or e}", file=sys.stderr)
        return 2


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's final flush does not fail again."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return  # not a real file (captured): nothing is flushed to the closed pipe
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, fd)
    os.close(devnull)


if __name__ == "__main__":
    raise SystemExit(main())
