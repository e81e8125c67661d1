"""The DNN observer's packed kernel data (blocks/packing.py, observers.ObserverData) and the
helpers of its numba forms (blocks/observer_loops.py), run in CPython."""
import math

import numpy as np

from fmuloop.blocks import observer_loops as ol
from fmuloop.blocks.nnkernels import project_into
from fmuloop.blocks.observers import DNNObserver, P_ARRAYS, W_ARRAYS, unpacked
from fmuloop.blocks.packing import pack


def test_pack_copies_into_one_buffer_and_returns_views_of_it():
    a, b = np.arange(6.0).reshape(2, 3), np.array([7.0, 8.0])
    buf, tab, (va, vb) = pack([a, b])
    assert buf.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 7.0, 8.0]
    assert tab.tolist() == [[0, 2, 3], [6, 2, 0]]
    assert np.array_equal(va, a) and np.array_equal(vb, b)
    va[1, 2] = -1.0
    assert buf[5] == -1.0                                # the same memory


def test_observer_named_tuples_are_views_of_the_packed_buffers():
    blk = DNNObserver(order=3, alpha_chain=[2.0], gamma_vf=[1.0, 2.0])
    p, w = blk.kernel_params, blk.kernel_work
    assert len(p.tab) == len(P_ARRAYS) and len(w.tab) == len(W_ARRAYS)
    q, v = unpacked(p, w)
    o, r, c = p.tab[0]                                   # C, (N - 1, n)
    assert (r, c) == q.C.shape == (2, 2)
    assert np.array_equal(p.buf[o:o + r * c], q.C.ravel())
    o, r, _ = p.tab[P_ARRAYS.index("f.gv")]              # (N n, 1) column of gamma_vf
    assert p.buf[o:o + r].tolist() == [1.0, 2.0] * 3 == q.f.gv.ravel().tolist()
    v.e[:] = (3.0, 4.0)                                  # scratch: the same memory
    o = w.tab[W_ARRAYS.index("e"), 0]
    assert w.buf[o:o + 2].tolist() == [3.0, 4.0]
    assert blk._e is v.e


def _sigmoid_two_branches(v):
    if v >= 0.0:
        return 1.0 / (1.0 + math.exp(-v))
    ev = math.exp(v)
    return ev / (1.0 + ev)


def test_branchless_sigmoid_is_the_two_branch_one_bit_for_bit():
    vs = np.random.default_rng(3).normal(0.0, 8.0, 2000).tolist()
    vs += [0.0, -0.0, 1e-300, -1e-300, 40.0, -40.0, 800.0, -800.0]
    assert all(ol._act(0, v) == _sigmoid_two_branches(v) for v in vs)
    assert math.isnan(ol._act(0, float("nan")))
    assert ol._act(1, 0.3) == math.tanh(0.3)


def test_project_quick_test_gives_project_into_results():
    rng = np.random.default_rng(5)
    on, mode = 1, 0
    for scale in (0.1, 2.4, 2.5, 2.6, 4.0):              # inside, at and beyond the bound 10
        W = rng.uniform(-1, 1, (8, 7)) * scale
        tau = rng.uniform(-1, 1, (8, 7)) + 0.5 * W       # <W, tau> > 0 mostly
        b2, den = 100.0, 0.01 * 100.0 + 2.0 * 0.1 * 100.0
        pb, pt = np.zeros(1), np.array([[0, 1, 1]])
        wb, wt = np.zeros(1), np.array([[0, 1, 1]])
        t1, t2 = tau.copy(), tau.copy()
        ol._project(W, t1, on, b2, den, mode, pb, pt, 0, wb, wt, 0)
        project_into(W, t2, on, b2, den, mode, np.zeros((1, 1)), np.zeros((1, 1)))
        assert np.array_equal(t1, t2)
