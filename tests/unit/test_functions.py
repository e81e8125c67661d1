"""blocks/functions.py: math_function through Block.evaluate."""
from __future__ import annotations

import numpy as np
import pytest

from fmuloop.blocks.base import REGISTRY
from fmuloop.blocks.functions import FUNCTIONS, MathFunction
from fmuloop.errors import ParameterError

NUMPY = {"tanh": np.tanh, "sin": np.sin, "cos": np.cos, "exp": np.exp, "atan": np.arctan,
         "square": np.square, "abs": np.abs}


def test_registered_without_state_with_feedthrough():
    assert REGISTRY["math_function"] is MathFunction
    b = MathFunction(f="tanh", n=3)
    assert not b.states and b.feedthrough == {"y": ("u",)} and b.linear_model() is None


@pytest.mark.parametrize("f", sorted(FUNCTIONS))
def test_each_function_is_numpys(f):
    u = np.linspace(-2.5, 2.5, 7)
    y, _ = MathFunction(f=f, n=u.size).evaluate(0.0, u={"u": u})
    np.testing.assert_array_equal(y["y"], NUMPY[f](u))


def test_unknown_function_is_refused_naming_the_choices():
    with pytest.raises(ParameterError, match=r"unknown function 'log'; expected one of tanh"):
        MathFunction(f="log")
