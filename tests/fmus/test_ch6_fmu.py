"""Chapter 6 with the robot FMU plant (diagrams/ch6_delay_fmu.yaml): only the plant block
changes (the disturbance of 6.6 wired into the FMU inputs td1, td2); a model-exchange FMU joins
the master's RK4, so the study equals the native one."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fmuloop.runner.app.api import load_diagram, run_diagram

DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"
SHORT = ["simulation.stop_time=2"]


@pytest.fixture(scope="module")
def native(shared_run):
    return shared_run(DIAGRAMS / "ch6_delay.yaml", SHORT)      # test_ch6.py's run


@pytest.mark.parametrize("fmu", ["two_link_robot", "two_link_robot_fmi3"])
def test_delay_study_with_the_me_fmu_plant_equals_native(built_fmus, native, fmu):
    d = load_diagram(DIAGRAMS / "ch6_delay_fmu.yaml",
                     SHORT + [f"blocks.plant.path={built_fmus[fmu]}"])
    res = run_diagram(d, plots=False)
    for key in ("rms_tracking", "rms_estimation"):
        np.testing.assert_allclose(res.metrics[key], native.metrics[key], rtol=1e-9,
                                   err_msg=key)
    # measured: max |q_fmu - q_native| = 4e-16 rad over 2 s (the C derivatives are the native
    # block's, bit for bit, up to the order of floating-point sums)
    assert np.max(np.abs(res.signals["plant.q"] - native.signals["plant.q"])) < 1e-12
    np.testing.assert_array_equal(res.signals["dist.y"], native.signals["dist.y"])
