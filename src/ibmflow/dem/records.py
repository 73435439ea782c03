"""The DEM loop's arguments as named records (numba takes named tuples of arrays, by field).

The kernels that Python calls (``advance``, ``rebuild``, ``evaluate`` in ``loop.py``) take these
records; the sweeps inside unpack them once. Arrays in a record are changed in place; what a
rebuild allocates anew (pairs, rows, history) is returned, not stored.
"""

from __future__ import annotations

from collections import namedtuple

# in particle order: the state the loop reads at the start and writes back at the end
Spheres = namedtuple("Spheres", "position velocity angular_velocity force torque")
# in cell order (renumbered at rebuilds; particle perm[k] is number k): the working copies,
# the per-sphere constants and the forces, velocities predicted to the end of the sub-step,
# and the work of the contact forces in the current advance: work[:, 0] on the sphere,
# work[:, 1] by the moving walls through its wall contacts; with 8 columns, work[:, 2:8] the
# sums of the contact force and torque the kicks applied (half of each force per kick, so over
# the sub-steps, trapezoidal); dxp the last drift (dx, dt w)
Numbered = namedtuple("Numbered", "perm x v w radius invm invi constraint fc tc vp wp work dxp")
# the box: lengths, periodic flags, walls (2 axis + side) and their velocities
Box = namedtuple("Box", "lengths periodic walls wall_velocity")
# what the sub-steps hold: lateral-fixed axis, external accelerations, relaxation factors
Loads = namedtuple("Loads", "flow_axis aext bext relax")
# the neighbour list's bookkeeping: wall history, reference positions, rebuild counters and
# the displacement bound since the last rebuild
Tracking = namedtuple("Tracking", "wall_hist ref_pos counters track")
