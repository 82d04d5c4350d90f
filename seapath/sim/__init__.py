"""Built-in vessel simulator: truth motion, exact IMU increments, sensor errors, datasets.

Public entry points:

* :class:`~seapath.sim.simulator.LiveSimulator` — block source for ``seapath run``
  (``next_block(duration_s) -> SimBlock``).
* :func:`~seapath.sim.dataset.write_dataset` — replay-format files plus truth.
* :data:`~seapath.sim.scenarios.SCENARIOS`, :func:`~seapath.sim.scenarios.override`.
"""
from seapath.sim.dataset import DatasetInfo, write_dataset
from seapath.sim.scenarios import SCENARIOS, Scenario, get_scenario, override
from seapath.sim.sensors import GRADES, ImuGrade, SensorTruth
from seapath.sim.simulator import LiveSimulator, SimBlock

__all__ = ["DatasetInfo", "GRADES", "ImuGrade", "LiveSimulator", "SCENARIOS", "Scenario", "SensorTruth",
           "SimBlock", "get_scenario", "override", "write_dataset"]
