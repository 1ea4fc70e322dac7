"""A small simulated mission (200 s, 100 Hz IMU, DVL, depth, USBL, navlog) for the tests
of what navfusion does with wrong input (plausibility, recovery, outputs, CLI)."""

from __future__ import annotations

import functools

from navfusion.io import save_mission

FILTER = "ins-dvl-usbl"


@functools.lru_cache(maxsize=1)
def small_mission():
    """Two 100 s legs of the usbl-survey scenario at 100 Hz (seed 2), simulated once."""
    from navfusion.sim.scenario import load_scenario, simulate

    spec, _ = load_scenario("usbl-survey")
    leg = {"altitude": 20.0, "rpm": 700, "duration": 100}
    spec = spec.model_copy(
        update={
            "plan": [{"heading_deg": 0.0, **leg}, {"heading_deg": 90.0, **leg}],
            "rates": spec.rates.model_copy(update={"imu": 100.0}),
            "vehicle": spec.vehicle.model_copy(
                update={"initial_depth": 100.0, "initial_speed": 1.5}
            ),
        }
    )
    return simulate(spec, seed=2)


def write_small_mission(folder):
    """The small mission saved as CSV into ``folder``; returns the folder."""
    return save_mission(small_mission(), folder)
