"""The output folder of one run: what ``fmuloop.output_folder`` needs to know of a run (the
files it always writes, its temporary names), and recording what it wrote in the manifest."""
from __future__ import annotations

from pathlib import Path

from fmuloop.output_folder import OutputFolder, owner_of

__all__ = ["RUN_RESULTS", "RUN_TEMP", "run_folder", "wrote"]

#: the files a run writes whatever its diagram says (its plots come on top)
RUN_RESULTS = ("signals.csv", "signals.npz", "signals.mat", "metrics.json", "run.json",
               "diagram.resolved.yaml", "profile.png", "report.html")
#: the recorder's streaming files: temporary names of a run
RUN_TEMP = ("signals.csv.part", "signals.csv.raw.part")


def run_folder(out: Path, existing: str = "replace", adopt: bool = False) -> OutputFolder:
    """The output folder of a run: its results replace (or, ``existing="refuse"``, refuse)
    those of an earlier run; ``adopt``: publish what a dead run left first (a sweep's worker
    that died)."""
    return OutputFolder(out, "run", existing=existing, results=RUN_RESULTS, temp=RUN_TEMP,
                        adopt=adopt)


def wrote(*paths) -> None:
    """Record results in the manifest of the output folder this process owns around them."""
    for p in paths:
        owner = owner_of(Path(p).parent)
        if owner is not None:
            owner.wrote(p)
