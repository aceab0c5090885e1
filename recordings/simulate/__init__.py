"""The simulator: laser scans of people walking among furniture, with exact ground truth.

DESIGN §8. ``simulate("hall", seed=7)`` returns a :class:`SimRun`, a re-iterable
:class:`recordings.model.Run` whose frames carry a :class:`recordings.model.FrameTruth`
in the run's "world" frame (the robot's first pose): persons, legs (with ``visible`` =
at least one returned beam of some scan is labelled with that leg, after dropouts and mixed
pixels), the true robot pose, and per scan each beam's class and object. A person (and its
legs) is *moving* when its body centre is faster than :data:`MOVING_SPEED` = 0.1 m/s.

Example::

    from recordings.simulate import SCENARIOS, simulate

    run = simulate("hall", seed=7, duration=20, lasers="dual", n_static=2)
    for frame in run:                      # re-iterable, identical every time
        truth = frame.truth                # FrameTruth in "world"
        merged = frame.merged()            # beam_class / beam_object merged too
    run.crowd.pos, run.robot_poses, run.odometry   # whole trajectories as arrays
    SCENARIOS["office"].params()           # every parameter with its default

Modules: ``world`` (walls, furniture, clutter), ``people`` (gait, groups, static people),
``robot`` (stop-and-go path, drifting wheel odometry), ``laser`` (vectorized ray casting,
noise, mixed pixels, dropouts), ``scenarios`` (office, hall, corridor and their
parameters), ``run`` (:func:`simulate`, :class:`SimRun`), ``cli`` (``qftrack simulate``).
"""

from recordings.simulate.laser import LaserSpec, ScanRender, raycast
from recordings.simulate.people import MOVING_SPEED, Crowd
from recordings.simulate.run import SimFrame, SimRun, simulate
from recordings.simulate.scenarios import SCENARIOS, Scenario, SimParams, SimulationError
from recordings.simulate.world import World

__all__ = ["MOVING_SPEED", "SCENARIOS", "Crowd", "LaserSpec", "Scenario", "ScanRender", "SimFrame",
           "SimParams", "SimRun", "SimulationError", "World", "raycast", "simulate"]
