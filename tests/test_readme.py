"""Every Python block of README.md runs as written (in a scratch folder), and its commands exist."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_python_blocks():
    assert len(BLOCKS) >= 2


@pytest.mark.parametrize("code", BLOCKS, ids=[f"block{i}" for i in range(len(BLOCKS))])
def test_readme_python_block_runs(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(README), "exec"), {"__name__": "__readme__"})


def test_readme_commands_are_registered():
    from mjlos.tools.cli import COMMANDS

    named = set(re.findall(r"`mjlos ([a-z]\w*)", README.read_text()))
    assert named, "no command named"
    assert named <= set(COMMANDS), named - set(COMMANDS)


def test_the_readme_states_the_ratios_bench_check_pins():
    """The README's pinned step-time ratios are ``STATED_CPU_RATIOS``, which ``mjlos bench
    --check`` measures again (a benchmark, not a timed test: the machine is shared)."""
    from mjlos.experiments.bench import STATED_CPU_RATIOS

    names = {"proposed_pred": "proposed_pred", "apf": "APF", "cbf": "CBF", "dwa": "DWA", "vo": "VO"}
    stated = ", ".join(f"{names[m]} {v:g}" for m, v in STATED_CPU_RATIOS.items())
    assert f"against the stated ratios ({stated})" in README.read_text()
