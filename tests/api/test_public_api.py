"""The public API: typed options and results, ``odtmesh.quality``, small signatures."""

from __future__ import annotations

import dataclasses
import inspect
import json
import math

import pytest
from click.testing import CliRunner
from conftest import SAMPLES

import odtmesh
from odtmesh.cli.group import cli

#: at most this many parameters in a public function's (or a class constructor's, records
#: of results and options aside) signature
MOST_PARAMETERS = 10


def _public_callables():
    """(name, object) of every public function and class of ``odtmesh`` and of the
    public modules it exports (``metrics``, ``smoothers``)."""
    for name in odtmesh.__all__:
        if name == "__version__":
            continue
        obj = getattr(odtmesh, name)
        if inspect.ismodule(obj):
            for sub in getattr(obj, "__all__", []):
                yield f"{name}.{sub}", getattr(obj, sub)
        else:
            yield name, obj


def test_no_public_signature_has_more_than_ten_parameters_or_a_private_one():
    seen = 0
    for name, obj in _public_callables():
        if not callable(obj):
            continue
        if inspect.isclass(obj) and (
            issubclass(obj, BaseException) or dataclasses.is_dataclass(obj)
        ):
            continue  # a record's fields are not a function's parameters
        try:
            sig = inspect.signature(obj)
        except (TypeError, ValueError):  # a builtin without a signature
            continue
        seen += 1
        params = [p for p in sig.parameters.values() if p.name != "self"]
        assert len(params) <= MOST_PARAMETERS, (name, len(params))
        assert not [p.name for p in params if p.name.startswith("_")], name
    assert seen > 15


def test_the_f_classes_and_the_new_names_are_top_level():
    assert odtmesh.Quadratic is odtmesh.metrics.Quadratic
    assert odtmesh.Expression is odtmesh.metrics.Expression
    assert odtmesh.Field is odtmesh.metrics.Field
    assert odtmesh.Density is odtmesh.metrics.Density
    assert odtmesh.iso(2).dim == 2
    for name in ("SmoothOptions", "SmoothInfo", "AdaptInfo", "QualityReport", "quality"):
        assert name in odtmesh.__all__ and name in dir(odtmesh)
    assert "geometry" not in odtmesh.__all__


@pytest.mark.parametrize(
    "args",
    [
        [],
        ["--metric", "quad:20,0,2", "-p", "1", "-p", "3"],
        ["--metric", "expr:x**4+y**2", "-p", "inf"],
    ],
)
def test_quality_is_what_the_json_of_the_command_prints(args):
    sq = SAMPLES / "square.vtu"
    r = CliRunner().invoke(cli, ["quality", str(sq), *args, "--json"])
    assert r.exit_code == 0, r.output
    metric = args[1] if args else "iso"
    ps = [float(v) for k, v in zip(args, args[1:]) if k == "-p"] or None
    rep = odtmesh.quality(sq, metric=metric, p=ps)
    assert isinstance(rep, odtmesh.QualityReport)
    assert json.loads(json.dumps(rep.as_dict(), default=float)) == json.loads(r.output)
    assert list(rep.as_dict()) == list(json.loads(r.output))  # the same keys, in order
    assert rep.radius_ratio.min == json.loads(r.output)["radius_ratio"]["min"]
    with pytest.raises(dataclasses.FrozenInstanceError):
        rep.vertices = 0  # type: ignore[misc]


def test_quality_of_a_mesh_value_and_its_bad_p():
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    rep = odtmesh.quality(mesh)
    assert set(rep.error) == {"1", "2", "inf"} and rep.min_dihedral is None
    assert rep == odtmesh.quality(SAMPLES / "square.vtu")
    assert odtmesh.quality(mesh, odtmesh.iso(2), p=1).error["1"] == rep.error["1"]
    for bad in (0.5, "2", True):
        with pytest.raises(odtmesh.MetricError, match="p must be"):
            odtmesh.quality(mesh, p=bad)
    assert odtmesh.quality(mesh, p=[math.inf]).error_method["inf"].startswith("exact")


@pytest.mark.parametrize(
    ("field", "value", "words"),
    [
        ("hessian_floor", 1.0, "Hessian floor"),
        ("hessian_floor", "0.1", "Hessian floor"),
        ("lp", 0.5, "L\\^p exponent"),
        ("sliver_tolerance", -0.1, "sliver tolerance"),
        ("sliver_tolerance", math.inf, "sliver tolerance"),
        ("corner_angle", 180, "corner angle"),
        ("transitions", "yes", "transitions must be True or False"),
        ("line_search", 1, "line_search must be True or False"),
        ("slivers", 0, "slivers must be True, False or None"),
        ("density", 3, "density must be a spec string"),
    ],
)
def test_smooth_options_reject_invalid_values(field, value, words):
    with pytest.raises(odtmesh.OdtmeshError, match=words):
        odtmesh.SmoothOptions(**{field: value})


def test_smooth_options_reject_unknown_names_and_are_frozen():
    with pytest.raises(TypeError, match="sweeps"):
        odtmesh.SmoothOptions(sweeps=3)  # type: ignore[call-arg]
    o = odtmesh.SmoothOptions(slivers=False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        o.slivers = True  # type: ignore[misc]
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    with pytest.raises(odtmesh.OdtmeshError, match="SmoothOptions"):
        odtmesh.smooth(mesh, sweeps=1, options={"slivers": False})  # type: ignore[arg-type]
    with pytest.raises(TypeError, match="density"):
        odtmesh.smooth(mesh, sweeps=1, density="expr:1")  # type: ignore[call-arg]


def test_the_flat_settings_of_the_command_line_are_checked_by_name():
    from odtmesh.smoothing.driver import smooth_arguments

    args = smooth_arguments({"smoother": "cvt2", "sweeps": 2, "density": "expr:1+x"})
    assert args == {
        "smoother": "cvt2",
        "sweeps": 2,
        "options": odtmesh.SmoothOptions(density="expr:1+x"),
    }
    with pytest.raises(odtmesh.OdtmeshError, match="'colour'"):
        smooth_arguments({"colour": 3})


def test_results_carry_typed_info():
    mesh = odtmesh.read(SAMPLES / "square.vtu")
    res = odtmesh.smooth(mesh, "odt1", sweeps=1)
    assert isinstance(res.info, odtmesh.SmoothInfo)
    assert res.info.smoother == "odt1" and res.info.dimension == 2
    assert res.info.cells == len(mesh.cells) and res.info.keep_topology is None
    ad = odtmesh.adapt(mesh, "iso", vertices=len(mesh.points), cycles=1, sweeps=0)
    assert isinstance(ad.info, odtmesh.AdaptInfo)
    assert ad.info.target == f"{len(mesh.points)} vertices" and ad.info.p == 1.0
