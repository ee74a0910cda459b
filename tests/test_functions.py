"""Tests for mrsolve.models.functions: analytic derivatives against central
differences, dict round trips, parsing of OpenSim 3 and 4 snippets, errors,
a regression against numbers computed with OpenSim 4.6, and (when the
``opensim`` package is installed) direct parity with OpenSim.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from mrsolve.models.exceptions import ModelFileError
from mrsolve.models.function_xml import find_function, parse_function
from mrsolve.models.functions import (
    Constant,
    Function,
    GCVSpline,
    LinearFunction,
    MultiplierFunction,
    PiecewiseConstantFunction,
    PiecewiseLinearFunction,
    PolynomialFunction,
    SimmSpline,
    Sine,
    StepFunction,
    function_from_dict,
)
from mrsolve.models.paths import data_dir

# Central differences: step in units of x, and the allowed
# |analytic - difference| relative to max(1, |analytic|).
FD_STEP = 1e-6
FD_TOL = 1e-6
# Points closer than this to a knot or transition end are not
# differentiated numerically (derivatives may jump there).
FD_MARGIN = 1e-4
# Parity with OpenSim: allowed |ours - OpenSim| relative to max(1, max |OpenSim|).
PARITY_TOL = 1e-12
# Allowed |ours - stored OpenSim number| for the knee spline (values ~1e-2).
REGRESSION_TOL = 1e-15

# gait10dof18musc/subject01.osim, CustomJoint knee_r, TransformAxis translation1:
# the SimmSpline inside its MultiplierFunction (scale 1.14724), knee angle [rad]
# to tibia translation along x [m] before scaling.
KNEE_X = (-2.0944, -1.74533, -1.39626, -1.0472, -0.698132, -0.349066, -0.174533, 0.197344,
          0.337395, 0.490178, 1.52146, 2.0944)  # fmt: skip
KNEE_Y = (-0.0032, 0.00179, 0.00411, 0.0041, 0.00212, -0.001, -0.0031, -0.005227, -0.005435,
          -0.005574, -0.005435, -0.00525)  # fmt: skip

# (x, f, f', f'') of that spline, computed with the opensim Python package 4.6
# (build 85aaf64): s = opensim.SimmSpline(); s.addPoint(x_i, y_i) for each
# knot; then s.calcValue(opensim.Vector(1, x)) and
# s.calcDerivative(opensim.StdVectorInt([0] * order), opensim.Vector(1, x)).
# -2.5 and 2.3 are outside the knots, -2.0944, 0.197344 and 2.0944 are knots.
KNEE_OPENSIM = [
    (-2.5, -0.010689669209195545, 0.0184656538688253, 0.0),
    (-2.0944, -0.0032, 0.0184656538688253, -0.02482509758618043),
    (-1.2, 0.004383123108905307, -0.0004303551064617026, -0.01859669392379388),
    (-0.5, 0.0005493311132300392, -0.008993052528098892, -0.014217634508111634),
    (0.0, -0.004499856517536013, -0.005646884209557036, 0.02376783442245496),
    (0.197344, -0.005227000000000001, -0.0021054000143871047, 0.01212364639449343),
    (0.3, -0.005391866809056791, -0.0012295196969390777, 0.0049407301143910825),
    (1.0, -0.005665277796453385, 0.0002459399440392846, 0.0012139744790588824),
    (2.0944, -0.00525, -1.3526141561142778e-05, -0.0016732413759526555),
    (2.3, -0.0052527809747049715, -1.3526141561142778e-05, 0.0),
]

_GRID = np.linspace(0.0, 2.0, 9)
_WIGGLE = np.sin(3.0 * _GRID) + 0.2 * _GRID**2

# (id, function, breakpoints where derivatives may jump)
CASES: list[tuple[str, Function, tuple[float, ...]]] = [
    ("Constant", Constant(0.02), ()),
    ("LinearFunction", LinearFunction(-1.3, 0.7), ()),
    ("LinearFunction-default", LinearFunction(), ()),
    ("PolynomialFunction", PolynomialFunction((0.5, -1.0, 2.0, 0.3)), ()),
    ("PolynomialFunction-constant", PolynomialFunction((3.0,)), ()),
    ("Sine", Sine(1.7, 2.3, 0.4, -0.2), ()),
    ("StepFunction", StepFunction(0.2, 0.7, 1.0, -2.0), (0.2, 0.7)),
    ("StepFunction-reversed", StepFunction(1.0, -1.0, -0.5, 2.0), (-1.0, 1.0)),
    ("SimmSpline-2", SimmSpline((0.0, 1.5), (1.0, -0.5)), (0.0, 1.5)),
    ("SimmSpline-3", SimmSpline((0.0, 1.0, 2.5), (1.0, 3.0, 2.0)), (0.0, 1.0, 2.5)),
    ("SimmSpline-4", SimmSpline((0.0, 1.0, 2.0, 3.5), (0.0, 1.0, 0.0, 2.0)), (0.0, 1.0, 2.0, 3.5)),
    ("SimmSpline-knee", SimmSpline(KNEE_X, KNEE_Y), KNEE_X),
    ("PiecewiseLinearFunction", PiecewiseLinearFunction((0, 1, 2), (0, 1, 3)), (0, 1, 2)),
    ("PiecewiseConstantFunction", PiecewiseConstantFunction((0, 1, 2), (4, 1, 2)), (0, 1, 2)),
    *[(f"GCVSpline-m{m}", GCVSpline(m, _GRID, _WIGGLE), tuple(_GRID)) for m in (1, 2, 3, 4)],
    ("MultiplierFunction", MultiplierFunction(SimmSpline(KNEE_X, KNEE_Y), 1.14724), KNEE_X),
    ("MultiplierFunction-nested", MultiplierFunction(MultiplierFunction(Sine(), 2.0), -1.5), ()),
]  # fmt: skip


def _sample(breaks: tuple[float, ...], rng: np.random.Generator) -> np.ndarray:
    """Random points over and beyond the breakpoints, away from each of them."""
    lo, hi = (min(breaks), max(breaks)) if breaks else (-2.0, 2.0)
    span = max(hi - lo, 1.0)
    x = rng.uniform(lo - 0.5 * span, hi + 0.5 * span, 400)
    if breaks:
        dist = np.min(np.abs(x[:, None] - np.asarray(breaks)[None, :]), axis=1)
        x = x[dist > FD_MARGIN]
    return x


@pytest.mark.parametrize("fn, breaks", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_derivatives_match_central_differences(fn: Function, breaks: tuple[float, ...]):
    rng = np.random.default_rng(20240611)
    x = _sample(breaks, rng)
    for order in (1, 2):
        analytic = fn.derivative(x, order)
        lower = fn.value if order == 1 else fn.derivative
        fd = (lower(x + FD_STEP) - lower(x - FD_STEP)) / (2 * FD_STEP)
        np.testing.assert_array_less(
            np.abs(analytic - fd), FD_TOL * np.maximum(1.0, np.abs(analytic))
        )


@pytest.mark.parametrize("fn", [c[1] for c in CASES], ids=[c[0] for c in CASES])
def test_dict_round_trip(fn: Function):
    d = json.loads(json.dumps(fn.to_dict()))
    assert d["type"] == type(fn).__name__
    back = function_from_dict(d)
    assert back == fn
    x = np.linspace(-3, 4, 57)
    np.testing.assert_array_equal(back.value(x), fn.value(x))
    np.testing.assert_array_equal(back.derivative(x, 2), fn.derivative(x, 2))


@pytest.mark.parametrize("fn", [c[1] for c in CASES], ids=[c[0] for c in CASES])
def test_shapes(fn: Function):
    assert isinstance(fn.value(0.3), float)
    assert isinstance(fn.derivative(np.float64(0.3)), float)
    assert isinstance(fn.derivative(1, order=2), float)
    x = np.linspace(-1, 3, 6).reshape(2, 3)
    for out in (fn.value(x), fn.derivative(x), fn.derivative(x, 2)):
        assert isinstance(out, np.ndarray) and out.shape == (2, 3)
    assert fn.value(x)[1, 2] == fn.value(float(x[1, 2]))
    assert fn.value([0.1, 0.2]).shape == (2,)


def test_derivative_order_must_be_1_or_2():
    for order in (0, 3):
        with pytest.raises(ValueError, match="order"):
            LinearFunction().derivative(0.0, order)


def test_knee_spline_matches_opensim_numbers():
    spline = SimmSpline(KNEE_X, KNEE_Y)
    for x, f, df, d2f in KNEE_OPENSIM:
        assert spline.value(x) == pytest.approx(f, rel=0, abs=REGRESSION_TOL)
        assert spline.derivative(x, 1) == pytest.approx(df, rel=0, abs=REGRESSION_TOL)
        assert spline.derivative(x, 2) == pytest.approx(d2f, rel=0, abs=REGRESSION_TOL)


def test_simm_spline_end_conditions():
    """Not natural: f''' at each end is that of the cubic through the four end
    points; three points give the parabola, two the line; linear outside."""
    x = np.array([0.0, 0.7, 1.5, 2.0, 3.1])
    y = np.array([0.2, 1.0, -0.3, 0.5, 0.1])
    s = SimmSpline(x, y)
    # f''' is constant on each piece; on the first and last pieces it is 6 times
    # the leading coefficient of the cubic through the four end points.
    for points, a, b in ((slice(0, 4), 0.1, 0.2), (slice(1, 5), 2.9, 3.0)):
        third = (s.derivative(b, 2) - s.derivative(a, 2)) / (b - a)
        assert third == pytest.approx(6 * np.polyfit(x[points], y[points], 3)[0], rel=1e-9)
    assert s.derivative(x[0], 2) != 0.0  # a natural spline would have 0 here
    parabola = np.polyfit([0.0, 1.0, 2.5], [1.0, 3.0, 2.0], 2)
    t = np.linspace(0.0, 2.5, 11)
    np.testing.assert_allclose(
        SimmSpline((0.0, 1.0, 2.5), (1.0, 3.0, 2.0)).value(t), np.polyval(parabola, t), atol=1e-14
    )
    line = SimmSpline((0.0, 2.0), (1.0, 0.0))
    assert line.value(-1.0) == pytest.approx(1.5) and line.value(3.0) == pytest.approx(-0.5)
    assert s.value(-1.0) == pytest.approx(s.value(0.0) - s.derivative(0.0))
    assert s.derivative(-1.0, 2) == 0.0 and s.derivative(4.0, 2) == 0.0


def test_piecewise_and_gcv_outside_the_range():
    pc = PiecewiseConstantFunction((0, 1, 2), (4, 1, 2))
    np.testing.assert_array_equal(pc.value([-5, 0.5, 1.5, 7]), [4, 4, 1, 2])
    pl = PiecewiseLinearFunction((0, 1), (0, 2))
    assert pl.value(-1.0) == -2.0 and pl.value(3.0) == 6.0
    lin = GCVSpline(1, (0, 1), (0, 2))  # natural linear spline: constant outside
    assert lin.value(-1.0) == 0.0 and lin.value(3.0) == 2.0
    quintic = GCVSpline(3, _GRID, _WIGGLE)  # quadratic outside
    assert quintic.derivative(-1.0, 2) == pytest.approx(quintic.derivative(-3.0, 2), abs=1e-12)
    np.testing.assert_allclose(quintic.value(_GRID), _WIGGLE, atol=1e-14)


# ---- parsing ---------------------------------------------------------------------

SPLINE_XML = "<SimmSpline><x> 0 1 2 3.5</x><y> 0 1 0 2</y></SimmSpline>"
SPLINE = SimmSpline((0, 1, 2, 3.5), (0, 1, 0, 2))


def _el(text: str) -> ET.Element:
    return ET.fromstring(text)


@pytest.mark.parametrize(
    "xml, expected",
    [
        # OpenSim 4 TransformAxis: the function element is named "function".
        (
            '<TransformAxis name="rotation1"><coordinates>knee_angle_r</coordinates>'
            '<axis>0 0 1</axis><LinearFunction name="function"><coefficients> 1 0'
            "</coefficients></LinearFunction></TransformAxis>",
            LinearFunction(1.0, 0.0),
        ),
        (
            '<TransformAxis name="translation1"><coordinates>knee_angle_r</coordinates>'
            f'<axis>1 0 0</axis><MultiplierFunction name="function"><function>{SPLINE_XML}'
            "</function><scale>1.14724</scale></MultiplierFunction></TransformAxis>",
            MultiplierFunction(SPLINE, 1.14724),
        ),
        # OpenSim 3 TransformAxis: a <function> wrapper.
        (
            '<TransformAxis name="rotation1"><coordinates>hip_flexion_r</coordinates>'
            "<axis>0 0 1</axis><function><LinearFunction><coefficients> 2 -0.5"
            "</coefficients></LinearFunction></function></TransformAxis>",
            LinearFunction(2.0, -0.5),
        ),
        (
            '<TransformAxis name="translation1"><coordinates></coordinates><axis>1 0 0</axis>'
            "<function><MultiplierFunction><function><Constant><value>0.02</value></Constant>"
            "</function><scale>0.98</scale></MultiplierFunction></function></TransformAxis>",
            MultiplierFunction(Constant(0.02), 0.98),
        ),
        # MovingPathPoint locations hold the function element directly.
        (f"<x_location>{SPLINE_XML}</x_location>", SPLINE),
        (
            f"<x_location><MultiplierFunction><function>{SPLINE_XML}</function>"
            "<scale>0.988523</scale></MultiplierFunction></x_location>",
            MultiplierFunction(SPLINE, 0.988523),
        ),
        (
            '<TransformAxis name="rotation2"><LinearFunction name="function"/></TransformAxis>',
            LinearFunction(1.0, 0.0),
        ),
    ],
)
def test_find_function(xml: str, expected: Function):
    assert find_function(_el(xml), "model.osim", "joint j") == expected


@pytest.mark.parametrize(
    "xml, expected",
    [
        ("<LinearFunction/>", LinearFunction(1.0, 0.0)),
        ("<Constant/>", Constant(0.0)),
        ("<Constant><value>-1.5</value></Constant>", Constant(-1.5)),
        ("<PolynomialFunction/>", PolynomialFunction((1.0,))),
        (
            "<PolynomialFunction><coefficients>1 2 3</coefficients></PolynomialFunction>",
            PolynomialFunction((1.0, 2.0, 3.0)),
        ),
        ("<Sine/>", Sine(1.0, 1.0, 0.0, 0.0)),
        (
            "<Sine><amplitude>2</amplitude><omega>3</omega><phase>0.5</phase>"
            "<offset>-1</offset></Sine>",
            Sine(2.0, 3.0, 0.5, -1.0),
        ),
        ("<StepFunction/>", StepFunction(0.99, 1.01, 0.0, 1.0)),
        (
            "<StepFunction><transition_start_time>0.2</transition_start_time>"
            "<transition_end_time>0.7</transition_end_time><start_value>1</start_value>"
            "<end_value>-2</end_value></StepFunction>",
            StepFunction(0.2, 0.7, 1.0, -2.0),
        ),
        (
            '<NaturalCubicSpline name=""><x> 0 1 2 3.5</x><y> 0 1 0 2</y></NaturalCubicSpline>',
            SPLINE,
        ),
        (
            "<PiecewiseLinearFunction><x>0 1</x><y>2 3</y></PiecewiseLinearFunction>",
            PiecewiseLinearFunction((0, 1), (2, 3)),
        ),
        (
            "<PiecewiseConstantFunction><x>0 1</x><y>2 3</y></PiecewiseConstantFunction>",
            PiecewiseConstantFunction((0, 1), (2, 3)),
        ),
        (
            '<GCVSpline name="s"><half_order>2</half_order><error_variance>0</error_variance>'
            "<x> 0 1 2 3</x><y> 0 1 0 1</y><weights> 1 1 1 1</weights>"
            "<coefficients> 0 0 0 0</coefficients></GCVSpline>",
            GCVSpline(2, (0, 1, 2, 3), (0, 1, 0, 1)),
        ),
        (
            f"<MultiplierFunction><function>{SPLINE_XML}</function></MultiplierFunction>",
            MultiplierFunction(SPLINE, 1.0),
        ),
    ],
)
def test_parse_function(xml: str, expected: Function):
    assert parse_function(_el(xml), "model.osim", "test") == expected


def _problem(xml: str, finder=parse_function) -> ModelFileError:
    with pytest.raises(ModelFileError) as info:
        finder(_el(xml), "model.osim", "joint knee_r translation1")
    assert info.value.path == "model.osim"
    return info.value


def test_unknown_function_type():
    e = _problem("<ExpressionBasedFunction><expression>x</expression></ExpressionBasedFunction>")
    assert e.element == "<ExpressionBasedFunction> in joint knee_r translation1"
    assert "unsupported function type" in e.problem and "SimmSpline" in e.problem
    e = _problem(
        '<TransformAxis><ExpressionBasedFunction name="function"/></TransformAxis>', find_function
    )
    assert "unsupported function type 'ExpressionBasedFunction'" in e.problem
    e = _problem("<x_location><MultiplierFunction><function><Foo/></function>"
                 "</MultiplierFunction></x_location>", find_function)  # fmt: skip
    assert e.element.startswith("<Foo> in <MultiplierFunction> in joint knee_r")


@pytest.mark.parametrize(
    "xml, words",
    [
        ("<SimmSpline><x> 0 1 2</x><y> 0 1</y></SimmSpline>", "x has 3 values but y has 2"),
        ("<SimmSpline><x> 0 1 abc</x><y> 0 1 2</y></SimmSpline>", "'abc'"),
        ("<SimmSpline><x> 0 2 1</x><y> 0 1 2</y></SimmSpline>", "strictly increasing"),
        ("<SimmSpline><x> 0 1 1</x><y> 0 1 2</y></SimmSpline>", "strictly increasing"),
        ("<SimmSpline><x> 0</x><y> 0</y></SimmSpline>", "at least 2"),
        ("<SimmSpline/>", "at least 2"),
        ("<PiecewiseLinearFunction><x>0 NaN</x><y>0 1</y></PiecewiseLinearFunction>", "finite"),
        ("<PiecewiseConstantFunction><x>1 0</x><y>0 1</y></PiecewiseConstantFunction>", "increas"),
        ("<Constant><value>1 2</value></Constant>", "one number"),
        ("<Constant><value>x</value></Constant>", "not a number"),
        ("<LinearFunction><coefficients>1 2 3</coefficients></LinearFunction>", "2 numbers"),
        ("<PolynomialFunction><coefficients/></PolynomialFunction>", "at least one"),
        ("<StepFunction><transition_start_time>1</transition_start_time>"
         "<transition_end_time>1</transition_end_time></StepFunction>", "must differ"),
        ("<GCVSpline><half_order>3</half_order><x>0 1 2</x><y>0 1 2</y></GCVSpline>", "at least 6"),
        ("<GCVSpline><half_order>5</half_order><x>0 1</x><y>0 1</y></GCVSpline>", "half_order"),
        ("<GCVSpline><x>0 1</x><y>0 1</y></GCVSpline>", "half_order"),
        ("<GCVSpline><half_order>2</half_order><error_variance>0.1</error_variance>"
         "<x>0 1 2 3</x><y>0 1 2 3</y></GCVSpline>", "not supported"),
        ("<MultiplierFunction><scale>2</scale></MultiplierFunction>", "expected one function"),
        ("<MultiplierFunction><function/></MultiplierFunction>", "holds 0"),
    ],
)  # fmt: skip
def test_malformed_function(xml: str, words: str):
    e = _problem(xml)
    assert words in e.problem
    assert e.element.startswith(f"<{_el(xml).tag}> in ")


def test_find_function_needs_exactly_one():
    assert "found none" in _problem("<TransformAxis><axis>1 0 0</axis></TransformAxis>",
                                    find_function).problem  # fmt: skip
    assert "<Constant>, <Sine>" in _problem("<x_location><Constant/><Sine/></x_location>",
                                            find_function).problem  # fmt: skip


def test_constructor_and_dict_errors():
    with pytest.raises(ValueError, match="strictly increasing"):
        SimmSpline((0, 0), (1, 2))
    with pytest.raises(ValueError, match="finite"):
        Constant(math.inf)
    with pytest.raises(ValueError, match="not a function dict"):
        function_from_dict({"type": "Polynomial"})
    with pytest.raises(ValueError, match="bad Sine dict"):
        function_from_dict({"type": "Sine", "frequency": 1.0})


# ---- the real models -------------------------------------------------------------


def _models() -> list[Path]:
    try:
        root = data_dir()
    except Exception:  # noqa: BLE001 - no shared data on this machine
        return []
    names = [
        "gait10dof18musc/subject01.osim",
        "gait10dof18musc/gait10dof18musc_generic.osim",
        "gait2392/subject01_simbody.osim",
        "emg_walking/ScaledModel.osim",
    ]
    return [root / n for n in names if (root / n).is_file()]


MODELS = _models()
needs_models = pytest.mark.skipif(not MODELS, reason="shared model data not found")


def _function_owners(path: Path) -> list[tuple[str, ET.Element]]:
    """(owner, parent) of every TransformAxis and MovingPathPoint location."""
    root = ET.parse(path).getroot()
    out = [(f"TransformAxis {ta.get('name')}", ta) for ta in root.iter("TransformAxis")]
    for p in root.iter("MovingPathPoint"):
        for loc in ("x_location", "y_location", "z_location"):
            elem = p.find(loc)
            if elem is not None:
                out.append((f"{p.get('name')} {loc}", elem))
    return out


@needs_models
@pytest.mark.parametrize("path", MODELS, ids=[p.parent.name + "/" + p.name for p in MODELS])
def test_every_model_function_parses(path: Path):
    owners = _function_owners(path)
    assert len(owners) > 20
    for owner, parent in owners:
        fn = find_function(parent, path, owner)
        assert np.all(np.isfinite(fn.value(np.linspace(-2.5, 2.5, 11))))


# ---- parity with OpenSim -----------------------------------------------------------


def _osim_eval(osim, f, xs: np.ndarray, order: int) -> np.ndarray:
    out = []
    for x in xs:
        v = osim.Vector(1, float(x))
        if order == 0:
            out.append(f.calcValue(v))
        else:
            out.append(f.calcDerivative(osim.StdVectorInt([0] * order), v))
    return np.array(out)


def _assert_parity(osim, ours: Function, theirs, xs: np.ndarray) -> None:
    for order in (0, 1, 2):
        ref = _osim_eval(osim, theirs, xs, order)
        got = ours.value(xs) if order == 0 else ours.derivative(xs, order)
        tol = PARITY_TOL * max(1.0, float(np.max(np.abs(ref))))
        np.testing.assert_allclose(got, ref, rtol=0, atol=tol, err_msg=f"order {order}")


def _probe(knots) -> np.ndarray:
    """Inside and outside the range, at the knots and just beside them."""
    k = np.asarray(knots, dtype=float)
    span = k[-1] - k[0]
    near = [k + d for d in (1e-14, -1e-14, 3e-13, -3e-13, 1e-9, -1e-9)]
    grid = np.linspace(k[0] - 0.3 * span, k[-1] + 0.3 * span, 201)
    return np.concatenate([grid, k, *near, (k[:-1] + k[1:]) / 2])


@needs_models
@pytest.mark.opensim
def test_opensim_parity_model_splines():
    import opensim as osim

    count = 0
    for path in MODELS:
        for elem in ET.parse(path).getroot().iter("SimmSpline"):
            ours = parse_function(elem, path, "test")
            theirs = osim.SimmSpline()
            for x, y in zip(ours.x, ours.y, strict=True):
                theirs.addPoint(x, y)
            _assert_parity(osim, ours, theirs, _probe(ours.x))
            count += 1
    assert count > 50


@pytest.mark.opensim
def test_opensim_parity_random_tabulated():
    import opensim as osim

    rng = np.random.default_rng(7)
    for n in (1, 2, 3, 4, 5, 8, 15):
        x = np.sort(rng.uniform(-3, 3, n))
        y = rng.normal(size=n)
        pairs = [
            (PiecewiseLinearFunction(x, y), osim.PiecewiseLinearFunction()),
            (PiecewiseConstantFunction(x, y), osim.PiecewiseConstantFunction()),
        ]
        if n >= 2:
            pairs.append((SimmSpline(x, y), osim.SimmSpline()))
        for ours, theirs in pairs:
            for xi, yi in zip(x, y, strict=True):
                theirs.addPoint(float(xi), float(yi))
            _assert_parity(osim, ours, theirs, _probe(x) if n > 1 else np.array([-1, x[0], 1]))


@pytest.mark.opensim
def test_opensim_parity_gcv_spline():
    import opensim as osim

    rng = np.random.default_rng(3)
    x = np.linspace(0.0, 2.5, 16) + rng.uniform(-0.03, 0.03, 16)
    y = np.cos(2.0 * x) + 0.1 * rng.normal(size=16)
    for m in (1, 2, 3, 4):
        theirs = osim.GCVSpline()
        theirs.setDegree(2 * m - 1)
        for xi, yi in zip(x, y, strict=True):
            theirs.addPoint(float(xi), float(yi))
        _assert_parity(osim, GCVSpline(m, x, y), theirs, _probe(x))


XML_CASES = [
    '<LinearFunction name="function"/>',
    "<LinearFunction><coefficients> -0.5 0.25</coefficients></LinearFunction>",
    "<Constant><value>0.02</value></Constant>",
    "<PolynomialFunction/>",
    "<PolynomialFunction><coefficients>0.5 -1 2 0.3</coefficients></PolynomialFunction>",
    "<Sine/>",
    "<Sine><amplitude>2</amplitude><omega>3</omega><phase>0.5</phase><offset>-1</offset></Sine>",
    "<StepFunction/>",
    "<StepFunction><transition_start_time>0.2</transition_start_time><transition_end_time>0.7"
    "</transition_end_time><start_value>1</start_value><end_value>-2</end_value></StepFunction>",
    '<NaturalCubicSpline name=""><x> 0 1 2 3.5</x><y> 0 1 0 2</y></NaturalCubicSpline>',
    "<PiecewiseConstantFunction><x> 0 1 2 3.5</x><y> 0 1 0 2</y></PiecewiseConstantFunction>",
    # The GCVSpline of opensim-core's testControllers_TugOfWar.osim.
    '<GCVSpline name="spline_slider"><half_order>3</half_order><error_variance>0'
    "</error_variance><x> 0 0.1 0.2 0.3 0.4 0.5 0.6 0.7 0.8 0.9 1</x><y> 0.573621 0.44629"
    " 0.319214 0.183898 0.0920755 0.0407125 -0.0085371 -0.040781 -0.0774591 -0.133466"
    " -0.219896</y><weights> 1 1 1 1 1 1 1 1 1 1 1</weights><coefficients> 0 0 0 0 0 0 0 0 0"
    " 0 0</coefficients></GCVSpline>",
    f"<MultiplierFunction><function>{SPLINE_XML}</function></MultiplierFunction>",
    "<MultiplierFunction><function><MultiplierFunction><function><Sine/></function><scale>2"
    "</scale></MultiplierFunction></function><scale>-1.5</scale></MultiplierFunction>",
]


@pytest.mark.parametrize(
    "xml", XML_CASES, ids=[_el(x).tag + str(i) for i, x in enumerate(XML_CASES)]
)
@pytest.mark.opensim
def test_opensim_parity_xml(xml: str, tmp_path: Path):
    """OpenSim reads the same element (defaults, renamed types included)."""
    import opensim as osim

    file = tmp_path / "function.xml"
    file.write_text(
        f'<?xml version="1.0"?>\n<OpenSimDocument Version="40000">{xml}</OpenSimDocument>'
    )
    theirs = osim.Function.safeDownCast(osim.OpenSimObject.makeObjectFromFile(str(file)))
    ours = parse_function(_el(xml), file, "test")
    assert theirs.getConcreteClassName() == type(ours).__name__
    xs = np.concatenate([np.linspace(-1.5, 4.5, 121), [0, 0.2, 0.7, 0.99, 1.01, 1, 2, 3.5]])
    _assert_parity(osim, ours, theirs, xs)


@needs_models
@pytest.mark.opensim
def test_opensim_parity_in_models():
    """Joint and moving-path-point functions as OpenSim's Model holds them."""
    import opensim as osim

    xs = np.linspace(-2.5, 2.5, 21)
    for path in MODELS:
        root = ET.parse(path).getroot()
        model = osim.Model(str(path))
        joints = {e.get("name"): e for e in root.iter("CustomJoint")}
        for j in range(model.getJointSet().getSize()):
            joint = osim.CustomJoint.safeDownCast(model.getJointSet().get(j))
            if joint is None:
                continue
            axes = {e.get("name"): e for e in joints[joint.getName()].iter("TransformAxis")}
            st = joint.getSpatialTransform()
            for i in range(6):
                ta = st.getTransformAxis(i)
                ours = find_function(axes[ta.getName()], path, ta.getName())
                _assert_parity(osim, ours, ta.getFunction(), xs)
        points = {e.get("name"): e for e in root.iter("MovingPathPoint")}
        forces = model.getForceSet()
        for k in range(forces.getSize()):
            muscle = osim.Muscle.safeDownCast(forces.get(k))
            if muscle is None:
                continue
            pps = muscle.getGeometryPath().getPathPointSet()
            for p in range(pps.getSize()):
                mpp = osim.MovingPathPoint.safeDownCast(pps.get(p))
                if mpp is None:
                    continue
                elem = points[mpp.getName()]
                for loc, theirs in (
                    ("x_location", mpp.get_x_location()),
                    ("y_location", mpp.get_y_location()),
                    ("z_location", mpp.get_z_location()),
                ):
                    ours = find_function(elem.find(loc), path, mpp.getName())
                    _assert_parity(osim, ours, theirs, xs)
