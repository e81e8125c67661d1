"""The plan compiler: references round-trip, random DAGs come out ordered, random cycles are
reported with their ports."""
from __future__ import annotations


import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fmuloop.runner.app.api import build, load_diagram
from fmuloop.runner.frontend.ports import PortRef, parse_connection, parse_ref

names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True)


@settings(deadline=None)
@given(names, names, st.one_of(st.none(), st.integers(0, 50)), st.integers(0, 50),
       st.booleans())
def test_reference_parse_print_round_trip(blk, port, a, b, index):
    if index and a is not None:
        ref = PortRef(blk, port, a, None, index=True)
    elif a is None:
        ref = PortRef(blk, port)
    else:
        ref = PortRef(blk, port, a, a + b + 1)
    assert parse_ref(str(ref)) == ref
    src, dst = parse_connection(f"{ref} -> {blk}.{port}")
    assert src == ref and dst == PortRef(blk, port)


@pytest.mark.parametrize("text", ["plant", "plant.", ".x", "plant.x[", "plant.x[1:2:3]",
                                  "pla nt.x", "plant.x[a]", "1plant.x", "plant.x.y"])
def test_bad_references_are_refused(text):
    with pytest.raises(ValueError):
        parse_ref(text)


def chain_diagram(n_blocks: int, edges: list[tuple[int, int]]) -> dict:
    """Blocks b0..bn-1, each a 'sum' of its inputs (direct feedthrough); a constant feeds
    every block so no input is left open."""
    ins: dict[int, list[int]] = {i: [] for i in range(n_blocks)}
    for a, b in edges:
        ins[b].append(a)
    blocks = {"c": {"type": "constant", "params": {"value": [1.0]}}}
    conns = []
    for i in range(n_blocks):
        srcs = ins[i] + [None]
        blocks[f"b{i}"] = {"type": "sum", "params": {"signs": "+" * len(srcs), "n": 1}}
        for k, a in enumerate(srcs):
            conns.append(f"{'c.y' if a is None else f'b{a}.y'} -> b{i}.in{k + 1}")
    return {"simulation": {"stop_time": 1.0, "step": 0.5}, "blocks": blocks,
            "connections": conns}


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 9), st.randoms(use_true_random=False))
def test_random_dags_are_ordered(n, rnd):
    order = list(range(n))
    rnd.shuffle(order)
    edges = [(order[i], order[j]) for i in range(n) for j in range(i + 1, n)
             if rnd.random() < 0.4]
    blocks, plan = build(load_diagram(chain_diagram(n, edges)))
    pos = {s.name: k for k, s in enumerate(plan.slots)}
    for a, b in edges:
        assert pos[f"b{a}"] < pos[f"b{b}"]


@settings(max_examples=40, deadline=None)
@given(st.integers(2, 7), st.randoms(use_true_random=False))
def test_random_cycles_are_torn_and_name_their_ports(n, rnd):
    cyc = list(range(n))
    rnd.shuffle(cyc)
    k = rnd.randint(2, n)
    loop = cyc[:k]
    edges = [(loop[i], loop[(i + 1) % k]) for i in range(k)]
    blocks, plan = build(load_diagram(chain_diagram(n, edges)))
    (lp,) = plan.loops
    cycle = lp.cycle
    assert cycle[0] == cycle[-1]
    named = {p.split(".")[0] for p in cycle}
    assert named == {f"b{i}" for i in loop} == set(lp.blocks)
    msg = lp.describe()
    for a, b in edges:
        assert f"b{a}.y -> b{b}.in" in msg
    # one tear breaks a simple cycle; the loop's span evaluates every member, the others
    # are outside it
    assert len(lp.tears) == 1 and lp.tears[0].block in lp.blocks
    span = {s.name for s in plan.visits[lp.start:lp.stop]}
    assert span == set(lp.blocks)
    assert not {s.name for s in plan.visits[:lp.start] + plan.visits[lp.stop:]} & span
