"""runner/expr.py: the whitelisted evaluator and compiled time functions."""
from __future__ import annotations

import keyword
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmuloop.runner.frontend import expr as E
from fmuloop.errors import DiagramError

# ----------------------------------------------------------------------------- constants


@pytest.mark.parametrize("text, expected", [
    ("1", 1.0), ("-2.5", -2.5), ("+3", 3.0), ("1 + 2*3", 7.0), ("(1 + 2)*3", 9.0),
    ("2**10", 1024.0), ("-2**2", -4.0), ("7/2", 3.5), ("pi/2", math.pi / 2), ("e", math.e),
    ("1e-3", 1e-3), ("deg(30)", math.pi / 6), ("sqrt(16)", 4.0), ("exp(0)", 1.0),
    ("log(e)", 1.0), ("log10(1000)", 3.0), ("sin(pi/2)", 1.0), ("cos(0)", 1.0),
    ("tanh(0)", 0.0), ("abs(-3)", 3.0), ("atan2(1, 1)", math.pi / 4), ("sign(-2)", -1.0),
    ("-inf", -math.inf),
])
def test_scalars(text, expected):
    v = E.evaluate(text)
    assert isinstance(v, float)
    assert v == pytest.approx(expected, rel=1e-15, abs=1e-15)


@pytest.mark.parametrize("text, expected", [
    ("[1, 2]", [1.0, 2.0]),
    ("(1, 2)", [1.0, 2.0]),
    ("[[1, 2], [3, 4]]", [[1.0, 2.0], [3.0, 4.0]]),
    ("diag(10, 15)", [[10.0, 0.0], [0.0, 15.0]]),
    ("diag([10, 15])", [[10.0, 0.0], [0.0, 15.0]]),
    ("diag(3)", [[3.0]]),
    ("diag([[1, 2], [3, 4]])", [1.0, 4.0]),
    ("diag(eye(2), 5)", [[1, 0, 0], [0, 1, 0], [0, 0, 5]]),
    ("eye(2)", [[1.0, 0.0], [0.0, 1.0]]),
    ("eye(2, 3)", [[1, 0, 0], [0, 1, 0]]),
    ("0.1*ones(3)", [0.1, 0.1, 0.1]),
    ("zeros(2, 1)", [[0.0], [0.0]]),
    ("linspace(-1, 1, 3)", [-1.0, 0.0, 1.0]),
    ("inv([[2, 0], [0, 4]])", [[0.5, 0.0], [0.0, 0.25]]),
    ("transpose([[1, 2]])", [[1.0], [2.0]]),
    ("kron(eye(2), [1, 2])", [[1, 2, 0, 0], [0, 0, 1, 2]]),
    ("hstack(1, [2, 3])", [1, 2, 3]),
    ("vstack([1, 2], [3, 4])", [[1, 2], [3, 4]]),
    ("[[1, 2], [3, 4]] @ [1, 1]", [3.0, 7.0]),
    ("2*eye(2) + 1", [[3, 1], [1, 3]]),
    ("[1, 2]**2", [1, 4]),
    ("sqrt([4, 9])", [2, 3]),
    ("deg([90, 180])", [math.pi / 2, math.pi]),
    ("[pi, -1]", [math.pi, -1]),
    ("[]", []),
])
def test_arrays(text, expected):
    v = E.evaluate(text)
    assert isinstance(v, np.ndarray) and v.dtype == float
    np.testing.assert_allclose(v, np.array(expected, dtype=float), rtol=1e-15, atol=1e-15)


def test_parse_value_walks_yaml():
    v = E.parse_value({"kp": "diag(10, 15)", "fs": [8.45, "2.35"], "n": 2, "on": True,
                       "none": None, "nested": {"a": ["pi", "1e-3"]}})
    np.testing.assert_array_equal(v["kp"], np.diag([10.0, 15.0]))
    assert v["fs"] == [8.45, 2.35] and v["n"] == 2 and isinstance(v["n"], int)
    assert v["on"] is True and v["none"] is None
    assert v["nested"]["a"] == [math.pi, 1e-3]


def test_parse_value_error_names_the_path():
    with pytest.raises(DiagramError) as ei:
        E.parse_value({"gains": ["1", "x"]}, "blocks.ctrl.params")
    assert "blocks.ctrl.params.gains[1]" in str(ei.value)
    assert "unknown name `x`" in str(ei.value)


def test_error_carries_file_line_where():
    with pytest.raises(DiagramError) as ei:
        E.evaluate("foo(1)", "blocks.ctrl.params.kp", file="d.yaml", line=12)
    err = ei.value
    assert (err.file, err.line, err.where) == ("d.yaml", 12, "blocks.ctrl.params.kp")
    assert str(err).startswith("d.yaml:12: blocks.ctrl.params.kp: ")
    assert isinstance(err, ValueError)


# ------------------------------------------------------------------------ bad expressions
BAD = [
    ("__import__('os')", "`__import__` is not an allowed function; allowed: abs"),
    ("__import__('os').system('ls')", "attribute access `.system`"),
    ("().__class__", "attribute access `.__class__`"),
    ("().__class__.__bases__[0].__subclasses__()", "not allowed"),
    ("open('x')", "`open` is not an allowed function"),
    ("eval('1')", "`eval` is not an allowed function"),
    ("t.real", "attribute access `.real`"),
    ("a.b", "attribute access `.b`"),
    ("[x for x in y]", "comprehensions are not allowed"),
    ("lambda: 1", "lambda is not allowed"),
    ("(lambda: 1)()", "only calls of named functions"),
    ("1 if 2 else 3", "conditional expression"),
    ("1 < 2", "comparisons are not allowed"),
    ("1 and 2", "`and`/`or` are not allowed"),
    ("not 1", "unary `not` is not allowed"),
    ("'str'", "strings (quoted text) are not allowed"),
    ("True", "`True` is not allowed"),
    ("None", "`None` is not allowed"),
    ("1j", "complex numbers are not allowed"),
    ("{1: 2}", "dict literals"),
    ("{1, 2}", "set literals"),
    ("f'{1}'", "f-strings are not allowed"),
    ("ones(3)[0]", "indexing `x[...]` is not allowed"),
    ("x", "unknown name `x`; allowed names: pi, e, inf"),
    ("t", "`t` (time) is only allowed in time expressions"),
    ("sin", "`sin` is a function: call it"),
    ("sin(1, 2)", "sin takes 1 argument, got 2"),
    ("eye()", "eye takes 1 to 2 arguments, got 0"),
    ("diag(k=1)", "keyword arguments are not allowed"),
    ("sin(*[1])", "star arguments `*x` are not allowed"),
    ("2^3", "`^` is not an allowed operator (write powers as **)"),
    ("7 % 2", "`%` is not an allowed operator"),
    ("7 // 2", "`//` is not an allowed operator"),
    ("1 +", "syntax error"),
    ("9**9**9", "arithmetic error (overflow"),
    ("1e400", "number too large"),
    ("1/0", "arithmetic error (divide by zero"),
    ("sqrt(-1)", "arithmetic error (invalid value"),
    ("inf - inf", "arithmetic error (invalid value"),
    ("eye(100000)", "larger than 1000000 elements"),
    ("zeros(10**7)", "larger than 1000000"),
    ("ones(1000)*ones(1001, 1)", "larger than 1000000 elements"),
    ("kron(ones(2000), ones(2000))", "larger than 1000000 elements"),
    ("eye(1.5)", "eye needs non-negative integer sizes, got 1.5"),
    ("eye(-1)", "non-negative integer sizes"),
    ("eye([2, 2])", "eye needs scalar arguments"),
    ("inv(ones(2, 2))", "arithmetic error (Singular matrix)"),
    ("inv([1, 2])", "inv needs a square matrix"),
    ("eye(2) @ ones(3)", "`@` of shapes (2, 2) and (3,) do not fit"),
    ("2 @ 3", "`@` needs vectors or matrices"),
    ("eye(1000) @ eye(1000)", "too much work"),
    ("inv(eye(1000))", "too much work"),
    ("[1, 2] + [1, 2, 3]", "cannot be combined"),
    ("[[1, 2], [3]]", "list items have different shapes"),
    ("[[[1]]]", "list literals nest at most two levels"),
    ("-" * 300 + "1", "nested too deeply"),
    ("1+" * 1500 + "1", "too long"),
    ("x" * (E.MAX_TEXT + 1), f"longer than {E.MAX_TEXT} characters"),
]


@pytest.mark.parametrize("text, message", BAD, ids=[b[0][:30] for b in BAD])
def test_bad_expressions_say_what_is_wrong(text, message):
    # the size limits refuse `9**9**9`, `eye(100000)` ... before computing them (no denial of
    # service): the message names the limit (see BAD)
    with pytest.raises(DiagramError) as ei:
        E.evaluate(text, "blocks.b.params.p")
    msg = str(ei.value)
    assert message in msg, msg
    assert msg.startswith("blocks.b.params.p: expression ")


def test_not_allowed_messages_list_what_is_allowed():
    msg = str(pytest.raises(DiagramError, E.evaluate, "a.b").value)
    assert "allowed: numbers, + - * / ** @" in msg and "diag, exp, eye" in msg
    msg = str(pytest.raises(DiagramError, E.evaluate, "foo(1)").value)
    assert "allowed: " + ", ".join(E.FUNCTIONS) in msg


def test_non_string_input():
    with pytest.raises(DiagramError, match="expected a text expression"):
        E.evaluate(3)  # type: ignore[arg-type]


# ------------------------------------------------------------------------------ properties
_IDENT = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,12}", fullmatch=True).filter(
    lambda s: not keyword.iskeyword(s) and s not in ("True", "False", "None"))


@settings(max_examples=200, deadline=None)
@given(name=_IDENT.filter(lambda s: s not in E.FUNCTIONS), arg=st.sampled_from(
    ["", "1", "'os'", "pi", "1, 2", "[1]"]))
def test_unknown_functions_rejected(name, arg):
    with pytest.raises(DiagramError) as ei:
        E.evaluate(f"{name}({arg})")
    msg = str(ei.value)
    assert f"`{name}` is not an allowed function" in msg or "not allowed" in msg \
        or "unknown name" in msg
    assert "allowed" in msg


@settings(max_examples=200, deadline=None)
@given(name=_IDENT.filter(lambda s: s not in E.CONSTANTS and s not in E.FUNCTIONS
                          and s != "t"))
def test_unknown_names_rejected(name):
    with pytest.raises(DiagramError, match=f"unknown name `{name}`; allowed names"):
        E.evaluate(f"1 + 2*{name}")


@settings(max_examples=200, deadline=None)
@given(base=st.sampled_from(["(1)", "pi", "[1, 2]", "diag(1, 2)", "()", "(t)", "e"]),
       attr=_IDENT)
def test_attributes_rejected(base, attr):
    with pytest.raises(DiagramError, match=f"attribute access `.{attr}` is not allowed"):
        E.evaluate(f"{base}.{attr}")
    with pytest.raises(DiagramError, match="not allowed"):
        E.time_function(f"sin(t) + {base}.{attr}")


_num = st.floats(min_value=-100, max_value=100, allow_nan=False).map(lambda x: round(x, 3))


def _quiet(f, x):
    with np.errstate(all="ignore"):
        return f(x)


def _exprs():
    leaf = _num.map(lambda x: (repr(x), np.float64(x)))
    def combine(children):
        def bin_(a, b, op):
            ta, va = a
            tb, vb = b
            f = {"+": np.add, "-": np.subtract, "*": np.multiply, "/": np.divide}[op]
            with np.errstate(all="ignore"):
                return f"({ta}) {op} ({tb})", f(va, vb)
        return st.one_of(
            st.builds(bin_, children, children, st.sampled_from("+-*/")),
            children.map(lambda a: (f"-({a[0]})", -a[1])),
            children.map(lambda a: (f"sin({a[0]})", _quiet(np.sin, a[1]))),
            children.map(lambda a: (f"tanh({a[0]})", _quiet(np.tanh, a[1]))),
            children.map(lambda a: (f"abs({a[0]})", np.abs(a[1]))),
        )
    return st.recursive(leaf, combine, max_leaves=12)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_exprs())
def test_arithmetic_matches_numpy(pair):
    text, expected = pair
    if not np.isfinite(expected):
        with pytest.raises(DiagramError, match="arithmetic error"):
            E.evaluate(text)
        return
    try:
        v = E.evaluate(text)
    except DiagramError as err:        # an intermediate 0/0 or x/0 that later got absorbed
        assert "arithmetic error" in str(err)
        return
    assert v == expected or (v == pytest.approx(float(expected), rel=1e-15))


@settings(max_examples=100, deadline=None)
@given(a=st.lists(_num, min_size=1, max_size=5), k=_num)
def test_vector_arithmetic_matches_numpy(a, k):
    text = f"{k}*{a!r} + diag({a!r}) @ ones({len(a)}) - {a!r}**2"
    x = np.array(a)
    np.testing.assert_array_equal(E.evaluate(text), k * x + np.diag(x) @ np.ones(len(a)) - x ** 2)


# -------------------------------------------------------------------------- time functions
Q1 = "0.52*sin(2*t)*(1-exp(-0.01*t**3))"
Q2 = "deg(30)*sin(1.5*t)"


def _hand(t):
    g = 1 - math.exp(-0.01 * t ** 3)
    dg = 0.03 * t ** 2 * math.exp(-0.01 * t ** 3)
    ddg = (0.06 * t - 0.0009 * t ** 4) * math.exp(-0.01 * t ** 3)
    s, c = math.sin(2 * t), math.cos(2 * t)
    q1 = 0.52 * s * g
    dq1 = 0.52 * (2 * c * g + s * dg)
    ddq1 = 0.52 * (-4 * s * g + 4 * c * dg + s * ddg)
    a = math.pi / 6
    return ([q1, a * math.sin(1.5 * t)], [dq1, 1.5 * a * math.cos(1.5 * t)],
            [ddq1, -2.25 * a * math.sin(1.5 * t)])


@pytest.mark.parametrize("t", [0.0, 0.3, 1.0, 2.7, 9.5])
def test_time_function_vs_hand_derived(t):
    f = E.time_function([Q1, Q2])
    assert f.n == 2
    q, dq, ddq = np.zeros(2), np.zeros(2), np.zeros(2)
    f.eval_into(t, q, dq, ddq)
    hq, hdq, hddq = _hand(t)
    np.testing.assert_allclose(q, hq, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(dq, hdq, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ddq, hddq, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(f.value(t), q)
    np.testing.assert_array_equal(f.d1(t), dq)
    np.testing.assert_array_equal(f.d2(t), ddq)
    assert f.values(t) == tuple(q) + tuple(dq) + tuple(ddq)


_TEMPLATES = [
    "{a}*sin({b}*t + {c})", "{a}*cos({b}*t)*exp(-{c}**2*t)", "{a}*tanh({b}*t - {c})",
    "{a}*t**3 + {b}*t**2 + {c}", "sqrt({a}**2 + 1 + t**2)*{b}", "{a}*atan({b}*t) + {c}*t",
    "exp({b}/10*sin(t))*{a}", "{a}*log(1 + t**2 + {c}**2)", "{a}*sinh({b}/5*t)/cosh(t/3)",
    "(1 - exp(-{b}**2*t**3/10))*{a}*sin(2*t)", "{a}*deg(30)*sin({b}*t)", "{a} + 0*t",
]


@settings(max_examples=120, deadline=None)
@given(tpl=st.sampled_from(_TEMPLATES), a=st.floats(-3, 3), b=st.floats(-3, 3),
       c=st.floats(-2, 2), t=st.floats(0, 5))
def test_time_derivatives_vs_finite_differences(tpl, a, b, c, t):
    f = E.time_function(tpl.format(a=f"({a!r})", b=f"({b!r})", c=f"({c!r})"))
    h = 1e-5
    fd1 = (f.value(t + h) - f.value(t - h)) / (2 * h)
    fd2 = (f.d1(t + h) - f.d1(t - h)) / (2 * h)
    scale = 1 + float(np.max(np.abs(f.value(t)) + np.abs(f.d1(t)) + np.abs(f.d2(t))))
    np.testing.assert_allclose(f.d1(t), fd1, atol=1e-6 * scale)
    np.testing.assert_allclose(f.d2(t), fd2, atol=1e-6 * scale)


def test_time_function_forms_and_writer():
    f = E.time_function("[sin(t), 2, cos(t)]")
    assert f.n == 3 and not f.constant
    g = E.time_function(["sin(t)", 2, "cos(t)"])
    np.testing.assert_array_equal(f.value(0.4), g.value(0.4))
    np.testing.assert_allclose(g.d1(0.4), [math.cos(0.4), 0, -math.sin(0.4)])
    np.testing.assert_allclose(g.d2(0.4), [-math.sin(0.4), 0, -math.cos(0.4)])
    assert E.time_function(["1", "pi"]).constant
    q, x = np.zeros(3), np.zeros(6)
    w = g.writer([(0, 0), (0, 0), (1, 3)])
    w(0.4, q, x, x)
    np.testing.assert_array_equal(x, np.r_[g.value(0.4), g.d1(0.4)])
    np.testing.assert_array_equal(q, g.value(0.4))
    with pytest.raises(ValueError):
        g.writer([(3, 0)])


def test_time_function_abs_sign_derivatives_almost_everywhere():
    f = E.time_function(["abs(t - 1)", "sign(t - 1)*t"])
    np.testing.assert_allclose(f.d1(0.5), [-1.0, -1.0])
    np.testing.assert_allclose(f.d1(2.0), [1.0, 1.0])
    np.testing.assert_allclose(f.d2(2.0), [0.0, 0.0])


def test_time_function_undefined_points_raise_math_errors():
    f = E.time_function("log(t)")
    with pytest.raises(ValueError):
        f.value(0.0)
    g = E.time_function("(t - 1)**0.5")     # math.pow, never a complex number
    assert g.value(2.0)[0] == 1.0
    with pytest.raises(ValueError):
        g.value(0.0)
    with pytest.raises(ZeroDivisionError):
        E.time_function("1/t").value(0.0)


def test_generated_code_has_no_builtins():
    f = E.time_function([Q1, "abs(t)", "atan2(t, 2)"])
    assert "__" not in f.source and "import" not in f.source
    assert f.eval_into.__globals__["__builtins"+"__"] == {}
    assert set(f.eval_into.__globals__) == {"__builtins__", "math", "_w"}


BAD_TIME = [
    ("t.real", "attribute access `.real`"),
    ("sin(t)[0]", "indexing"),
    ("__import__('os')", "`__import__` is not an allowed function"),
    ("diag(t)", "`diag` is not an allowed function of time; allowed: abs, acos"),
    ("x*t", "unknown name `x`; allowed names: t, pi, e, inf"),
    ("t @ t", "`@` is not allowed in time expressions"),
    ("diag(1, 2)*t", "must be a scalar, this part has shape (2, 2)"),
    ("[t, [t]]", "a time expression component must be a scalar"),
    ("(2*t)**10**4", "powers of t too large"),
    ("((2*t)**30)**40", "powers of t too large"),
    ("t/0", "undefined"),
    ("sin(t) if t else 0", "conditional expression"),
    ("'sin(t)'", "strings"),
    ("+".join(["sin(t)"] * 100), "too long for a time expression"),
    ("1/0 + t", "divide by zero"),
    ("inf*t", "must be finite"),
]


@pytest.mark.parametrize("text, message", BAD_TIME, ids=[b[0][:30] for b in BAD_TIME])
def test_bad_time_expressions(text, message):
    with pytest.raises(DiagramError) as ei:
        E.time_function(text, "blocks.ref.params.q")
    assert message in str(ei.value), str(ei.value)
    assert str(ei.value).startswith("blocks.ref.params.q")


@pytest.mark.parametrize("bad", [[], [None], [True], {"a": 1}, 3])
def test_bad_time_function_arguments(bad):
    with pytest.raises(DiagramError):
        E.time_function(bad)  # type: ignore[arg-type]


def test_list_of_components_names_the_component():
    with pytest.raises(DiagramError, match=r"blocks\.r\.params\.q\[1\]: expression 'y\*t'"):
        E.time_function(["sin(t)", "y*t"], "blocks.r.params.q")


def test_time_function_pickles_and_caches():
    import pickle
    f = E.time_function([Q1, Q2])
    assert E.time_function([Q1, Q2]) is f
    g = pickle.loads(pickle.dumps(f))
    assert g.values(1.1) == f.values(1.1)


def test_a_kernels_numbers_are_read_from_p_and_its_source_is_the_forms():
    """Two expressions of one form give one kernel source; the numbers come from p."""
    from fmuloop.runner.frontend.expr import time_function

    out = []
    for text in ("2*sin(t/10) + 5", "3*sin(t/5) + 10.5"):
        f = time_function(text, "x")
        k = f.kernel([(0, 0, 0), (1, 0, 1)], constants=1)
        y = np.zeros(2)
        k(0.7, (), (), (y,), (None, f.constants_of(k)), ())
        np.testing.assert_allclose(y, [*f.values(0.7)[:1], f.values(0.7)[1]], rtol=1e-15)
        out.append(k.__fmuloop_source__)
        with pytest.raises(ValueError, match="argument p"):
            f.kernel([(0, 0, 0)], "t, x, u, y, w", constants=0)
    assert out[0] == out[1] and "cst = p[1]" in out[0]
