"""Hostile YAML documents (diagrams, sweep files, --set values) and a probe that feeds one to
the real command line in a fresh process and measures it: exit code, stderr, CPU seconds and
peak resident memory. Used by test_hostile_yaml.py and bench/bench_hostile_yaml.py."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path


def laughs(width: int = 9, depth: int = 9) -> str:
    """The billion laughs: each level a list of ``width`` aliases of the previous one."""
    lines = ["a0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for k in range(1, depth):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * width) + "]")
    return "\n".join(lines) + "\n"


def mapping_laughs(depth: int = 30) -> str:
    """Mappings doubling through two aliases per level (2^30 leaves)."""
    lines = ["m0: &m0 {x: lol}"]
    lines += [f"m{k}: &m{k} {{l: *m{k - 1}, r: *m{k - 1}}}" for k in range(1, depth)]
    return "\n".join(lines) + "\n"


def merge_laughs(depth: int = 30) -> str:
    """Merge keys over aliases that double the merged mapping per level."""
    lines = ["k0: &k0 {a0: 1}"]
    lines += [f"k{k}: &k{k} {{<<: [*k{k - 1}, *k{k - 1}], a{k}: {{<<: *k{k - 1}}}}}"
              for k in range(1, depth)]
    return "\n".join(lines) + "\n"


def parameter_laughs(depth: int = 8) -> str:
    """The billion laughs through ``$name`` parameters (each level ten uses of the last)."""
    lines = ["parameters:", "  p0: [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    lines += [f"  p{k}: [" + ", ".join([f"$p{k - 1}"] * 10) + "]" for k in range(1, depth)]
    return "\n".join(lines) + "\n" + DIAGRAM.replace("KVALUE", f"$p{depth - 1}")


def alias_depth(levels: int = 40) -> str:
    """Each alias nests the previous structure one list deeper: deep only once expanded."""
    lines = ["d0: &d0 [[[[1]]]]"]
    lines += [f"d{k}: &d{k} [[[*d{k - 1}]]]" for k in range(1, levels)]
    return "\n".join(lines) + "\n"


DIAGRAM = """\
simulation: {stop_time: 0.01, step: 1.0e-3}
blocks:
  c: {type: constant, params: {value: 1}}
  g: {type: gain, params: {k: KVALUE}}
connections: [c.y -> g.u]
log: [g.y]
"""

#: name -> (what is fed: "diagram" | "sweep" | "set", the text, a substring of the error)
CASES = {
    "billion_laughs": ("diagram", laughs(), "more than 100000 values after expanding aliases"),
    "billion_laughs_wide": ("diagram", laughs(30, 6), "more than 100000 values"),
    "mapping_laughs": ("diagram", mapping_laughs(), "more than 100000 values"),
    "merge_laughs": ("diagram", merge_laughs(), "more than 100000 values"),
    "laughs_in_sweep_file": ("sweep", laughs() + "grid: {simulation.seed: *a8}\n",
                             "more than 100000 values"),
    "laughs_in_set_value": ("set", "[" + laughs().replace("\n", ", ").rstrip(", ") + "]",
                            "is refused: more than 100000 values"),
    "parameter_laughs": ("diagram", parameter_laughs(),
                         "the $name parameters expand to more than 100000 values"),
    "deep_flow": ("diagram", "a: " + "[" * 100_000 + "]" * 100_000 + "\n",
                  "nested more than 64 levels deep"),
    "deep_block": ("diagram", "".join(f"{'  ' * k}k{k}:\n" for k in range(200)) + "  " * 200
                   + "x: 1\n", "nested more than 64 levels deep"),
    "deep_through_aliases": ("diagram", alias_depth(), "levels deep (after expanding aliases)"),
    "deep_sweep_file": ("sweep", "grid: " + "{a: " * 5000 + "1" + "}" * 5000 + "\n",
                        "nested more than 64 levels deep"),
    "recursive_list": ("diagram", "x: &a [1, *a]\n", "recursive YAML"),
    "recursive_mapping": ("diagram", "x: &a {y: [*a]}\n", "recursive YAML"),
    "recursive_merge": ("diagram", "x: &a {<<: *a, y: 1}\n", "recursive YAML"),
    "recursive_sweep_file": ("sweep", "variants: &v [{simulation.seed: 1}, *v]\n",
                             "recursive YAML"),
    "nul_raw": ("diagram", DIAGRAM.replace("g: {", "g\0: {"),
                "character U+0000 is not allowed in YAML"),
    "nul_escaped": ("diagram", DIAGRAM.replace("k: KVALUE", 'k: "1\\0"'),
                    "U+0000 (NUL)"),
    "bell_escaped": ("diagram", DIAGRAM.replace("k: KVALUE", 'k: "\\a"'), "U+0007"),
    "nul_in_sweep_file": ("sweep", 'variants: [{blocks.g.params.k: "\\0"}]\n', "U+0000"),
    "int_5000_digits": ("diagram", DIAGRAM.replace("KVALUE", "9" * 5000),
                        "a number of 5000 characters (at most 100)"),
    "negative_int_5000_digits": ("diagram", DIAGRAM.replace("KVALUE", "-" + "7" * 5000),
                                 "a number of 5001 characters"),
    "float_5000_digits": ("diagram", DIAGRAM.replace("KVALUE", "0." + "3" * 5000),
                          "a number of 5002 characters"),
    "int_5000_digits_in_set": ("set", "9" * 5000, "a number of 5000 characters"),
    "int_5000_digits_in_sweep": ("sweep", "grid: {blocks.g.params.k: [" + "8" * 5000 + "]}\n",
                                 "a number of 5000 characters"),
    "huge_document": ("diagram", DIAGRAM.replace("KVALUE", "2") + "#" * 2_000_000 + "\n",
                      "characters, more than 1000000"),
    "huge_file": ("diagram", DIAGRAM.replace("KVALUE", "2") + "#" * 5_000_000 + "\n",
                  "the file is larger than 4000000 bytes"),
    "many_values": ("diagram", "x: [" + "1," * 490_000 + "1]\n", "more than 100000 values"),
    "long_texts": ("diagram", "x: [" + ", ".join(["a" * 9_000] * 110) + "]\n",
                   "simulation"),
    "date_value": ("diagram", DIAGRAM.replace("KVALUE", "2020-01-01"),
                   "reads as a date, which is not a diagram value"),
    "set_value": ("diagram", DIAGRAM.replace("KVALUE", "!!set {a, b}"),
                  "a set (tag:yaml.org,2002:set) is not a diagram value"),
    "omap_value": ("diagram", DIAGRAM.replace("KVALUE", "!!omap [a: 1]"), "a omap"),
    "binary_value": ("diagram", DIAGRAM.replace("KVALUE", "!!binary aGk="), "reads as a bytes"),
}

PROBE = """\
import io, json, resource, sys, time
from contextlib import redirect_stderr, redirect_stdout
from fmuloop.runner.app.cli import main
import fmuloop.runner.app.sweep, fmuloop.blocks.registry as r
r.all_block_types()


def peak_mb(reset=False):
    # the peak RSS since the last reset (Linux VmHWM, reset through clear_refs), else the
    # process's peak
    try:
        if reset:
            with open("/proc/self/clear_refs", "w") as f:
                f.write("5")
        with open("/proc/self/status") as f:
            return next(int(l.split()[1]) for l in f if l.startswith("VmHWM")) / 1024
    except (OSError, StopIteration):
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


out = []
for args in json.loads(sys.argv[1]):
    peak_mb(reset=True)
    err = io.StringIO()
    cpu, wall = time.process_time(), time.perf_counter()
    with redirect_stderr(err), redirect_stdout(io.StringIO()):
        rc = main(args)
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    out.append({"rc": rc, "stderr": err.getvalue(), "cpu": cpu, "wall": wall,
                "rss_mb": peak_mb()})
print(json.dumps(out))
"""


def _args(name: str, folder: Path) -> list[str]:
    """The command line that feeds case ``name`` (files written into ``folder``)."""
    kind, text, _ = CASES[name]
    folder.mkdir(parents=True, exist_ok=True)
    d = folder / "d.yaml"
    d.write_text(DIAGRAM.replace("KVALUE", "2") if kind != "diagram" else text)
    if kind == "diagram":
        return ["validate", str(d)]
    if kind == "set":
        return ["validate", str(d), "--set", f"blocks.g.params.k={text}"]
    s = folder / "s.yaml"
    s.write_text(text)
    return ["sweep", str(d), str(s), "--out", str(folder / "out"), "--workers", "1"]


def probe(names: list[str], folder: Path) -> dict[str, dict]:
    """Run the cases ``names`` through ``fmuloop validate`` (a diagram or a --set value) or
    ``fmuloop sweep`` (a sweep file), one after the other in one fresh process; per case its
    exit code, stderr, CPU and wall seconds and peak RSS (MB, reset before each case)."""
    args = [_args(n, folder / n) for n in names]
    p = subprocess.run([sys.executable, "-c", PROBE, json.dumps(args)], capture_output=True,
                       text=True, timeout=600, cwd=folder)
    if p.returncode != 0:
        raise RuntimeError(f"the probe failed: {p.stderr[-2000:]}")
    return dict(zip(names, json.loads(p.stdout)))
