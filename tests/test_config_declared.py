"""Each setting declared once (issue 18): validation, the compiled record and the docs' table are
generated from the field declarations of :class:`ControllerConfig`; the mission owns its geometry."""

import dataclasses
import math
import statistics
from pathlib import Path

import numpy as np
import pytest

from mjlos.baselines import apf, dwa, vo
from mjlos.baselines.common import pack_config
from mjlos.core.config import ControllerConfig, distance_setpoint
from mjlos.core.declare import Interval, Items, record_dtype, setting, validate
from mjlos.core.missions import MISSIONS
from mjlos.core.params import DERIVED, PARAMS, pack_params, parameters_page
from mjlos.core.world import WorldConfig
from mjlos.errors import InputError
from mjlos.tools import cli, spread
from mjlos.tools.params import PAGE_CONFIGS

ROOT = Path(__file__).resolve().parents[1]
FIELDS = dataclasses.fields(ControllerConfig)


@pytest.mark.parametrize("f", FIELDS, ids=[f.name for f in FIELDS])
def test_every_field_is_declared(f):
    m = f.metadata
    assert m["group"] and m["doc"] and m["source"], f.name
    assert isinstance(m["unit"], str)
    how = m["compiled"]
    assert how is True or (isinstance(how, str) and how) or isinstance(how, dict), f.name
    if f.type not in ("float", "float | None", "int", "bool"):
        assert how is not True, f"{f.name}: a {f.type} cannot travel as is"


def _interval_fields():
    return [f for f in FIELDS if isinstance(f.metadata["rule"], Interval)]


@pytest.mark.parametrize("f", _interval_fields(), ids=lambda f: f.name)
def test_ranges_are_enforced_at_their_ends(f):
    lo, hi, lo_open, hi_open = f.metadata["rule"].bounds
    step = 1 if f.type == "int" else 1e-6
    cases = [(lo, not lo_open), (lo - step, False)]
    if math.isfinite(hi):
        cases += [(hi, not hi_open), (hi + step, False)]
    for v, ok in cases:
        v = int(v) if f.type == "int" else float(v)
        if (f.name == "delta_in" and v >= 1e-2) or (f.name == "delta_out" and v <= 1e-3):
            continue  # the delta_in < delta_out relation, tested below
        if ok:
            assert getattr(ControllerConfig(**{f.name: v}), f.name) == v
        else:
            with pytest.raises(InputError, match=rf"ControllerConfig\.{f.name}: expected .*got"):
                ControllerConfig(**{f.name: v})


@pytest.mark.parametrize(
    "kw, needle",
    [
        (dict(altitude=1000.5), r"altitude: expected a number in \(0, 1000\] m, got 1000.5"),
        (dict(lead=-1), r"lead: expected a number in \[0, 1000\] m, got -1"),
        (dict(n_samples=1), r"n_samples: expected an integer in \[2, 10000\], got 1"),
        (dict(dt=0.0), r"dt: expected a number > 0, got 0.0"),
        (dict(w_pace=-0.1), r"w_pace: expected a number >= 0, got -0.1"),
        (dict(cruise_u=True), r"cruise_u: expected a finite number"),
        (dict(clearance="fancy"), r"clearance: expected one of \('sdf', 'printed'\), got 'fancy'"),
        (dict(lambda0=(1.0, 1.0, 0.0, 1.0, 1.0)), r"lambda0: expected 5 values > 0"),
        (dict(alpha=(0.5,)), r"alpha: expected 5 values, got"),
        (dict(eigen_design="eq35", anchors=(0.5, 0.2)), r"anchors: expected 1 to 64 increasing"),
        (dict(anchors=(0.0, 0.5)), r"anchors: eigen_design='table2' needs the Table 2 anchors"),
        (dict(delta_in=0.02), r"delta_in: expected < delta_out=0.01, got 0.02"),
    ],
)
def test_validation_names_field_value_and_range(kw, needle):
    with pytest.raises(InputError, match=needle):
        ControllerConfig(**kw)


def test_api_stays_flat():
    cfg = ControllerConfig(lead=15.0)
    assert cfg.lead == 15.0 and dataclasses.replace(cfg, w_pace=20).w_pace == 20
    paper = ControllerConfig.paper()
    assert paper.clearance == "printed" and paper.cruise_u is None
    assert ControllerConfig().d_d == distance_setpoint(10.0, 20.0) == math.hypot(10.0, 20.0)


def _compiled_names():
    out = []
    for f in FIELDS:
        how = f.metadata["compiled"]
        out += list(how) if isinstance(how, dict) else [f.name] if how is True else []
    return out


def test_record_is_generated_from_the_declarations():
    assert list(PARAMS.names) == _compiled_names() + [d.name for d in DERIVED]
    for cfg in (ControllerConfig(), ControllerConfig.paper(), ControllerConfig(uav_goal="ahead")):
        r = pack_params(cfg, (1.0, 2.0, 3.0), (4.0, 5.0, 0.0), 0.2, 0.3, 0.4)[0]
        for f in FIELDS:
            how, v = f.metadata["compiled"], getattr(cfg, f.name)
            if how is True:
                assert r[f.name] == (math.inf if v is None else v), f.name
            elif isinstance(how, dict):
                assert all(r[flag] == (v == value) for flag, value in how.items()), f.name
        assert r["d_d"] == cfg.d_d and r["inflate_u"] == 0.2 + cfg.buffer
        assert r["inflate_v"] == 0.3 + cfg.buffer and r["top_v"] == 0.4 + cfg.buffer
        assert list(r["goal_u"]) == [1.0, 2.0, 3.0] and list(r["goal_v"]) == [4.0, 5.0, 0.0]
    assert pack_params(ControllerConfig.paper())[0]["cruise_v"] == math.inf


def test_a_setting_that_cannot_travel_must_say_so():
    @dataclasses.dataclass(frozen=True)
    class Toy:
        x: float = setting(1.0, "m", "> 0", "eq. 1", "a length", group="g")
        xs: tuple = setting((1.0,), "", Items((1, 2)), "eq. 2", "lengths", group="g")

    with pytest.raises(TypeError, match=r"Toy\.xs: a tuple setting needs compiled="):
        record_dtype(Toy)
    with pytest.raises(ValueError, match="range: expected"):
        setting(1.0, "m", "0 < x", "eq. 1", "bad", group="g")
    validate(Toy())


@pytest.mark.parametrize("cls", [apf.APFConfig, dwa.DWAConfig, vo.VOConfig])
def test_baselines_share_the_generator(cls):
    scalars = [f.name for f in dataclasses.fields(cls) if f.type in ("float", "int", "bool")]
    assert all(f.metadata["group"] for f in dataclasses.fields(cls))  # declared with setting()
    assert list(record_dtype(cls).names) == scalars
    rec = pack_config(cls())[0]
    assert all(rec[n] == getattr(cls(), n) for n in scalars)


def test_parameters_doc_is_up_to_date():
    doc = ROOT / "docs" / "parameters.md"
    assert doc.read_text(encoding="utf-8") == parameters_page(PAGE_CONFIGS), (
        "docs/parameters.md is stale: run `mjlos params --write docs/parameters.md`"
    )
    assert all(f"| `{f.name}` |" in parameters_page(PAGE_CONFIGS) for f in FIELDS)


def test_params_and_spread_commands(capsys, tmp_path):
    assert cli.main(["params", "--check", str(ROOT / "docs" / "parameters.md")]) == 0
    stale = tmp_path / "p.md"
    stale.write_text("old")
    assert cli.main(["params", "--check", str(stale)]) == 1
    assert cli.main(["spread", "--worst", "3"]) == 0
    assert "median" in capsys.readouterr().out


def test_config_field_spread_bar():
    """The median field's name is written in at most 2 source files (issue 18)."""
    found = spread.spread(ROOT)
    assert statistics.median(len(v) for v in found.values()) <= 2
    assert all("mjlos/core/params.py" not in v for n, v in found.items() if n != "buffer")


def test_the_mission_is_the_source_of_its_geometry():
    forward = MISSIONS["forward"]
    # the config's and the world sampler's defaults are the default mission's
    assert (ControllerConfig().lead, ControllerConfig().altitude) == (
        forward.lead,
        forward.altitude,
    )
    assert (WorldConfig().altitude, WorldConfig().uav_ahead) == (
        forward.altitude,
        forward.start_ahead,
    )
    for m in MISSIONS.values():
        cfg = m.config()
        assert (cfg.lead, cfg.altitude) == (m.lead, m.altitude) and cfg.d_d == m.d_d
        assert m.d_d == distance_setpoint(m.lead, m.altitude)
        w = m.world("sparse", 0)
        assert w.goal_u[2] == m.altitude and w.start_u[2] == m.altitude
    with pytest.raises(InputError, match="the mission's"):
        forward.world("sparse", 0, altitude=30.0)
    assert np.isclose(MISSIONS["fig8"].d_d, 30.0)
