"""host/runtime/odometry.py ``with_pose``: the fast copy is ``dataclasses.replace`` (issue 20).

The mutation run found the plain version (``with_pose_reference``, the fallback for a Measurement
subclass or one that cannot be copied field by field) run by no test, and the fast copy's field
names unchecked: both must give the same Measurement, every other field kept, the pose marked as
measured (not dead-reckoned).
"""

from __future__ import annotations

import dataclasses

from host.runtime.odometry import with_pose, with_pose_reference
from host.team.controller import Measurement

M = Measurement(x=1.0, y=2.0, phi=0.3, omega_r=4.0, omega_l=5.0, stamp=6.0, battery_voltage=7.2,
                applied_duty=(0.1, 0.2), gyro_z=0.4, pose_stamp=None, stamp_uncertainty=0.01,
                pose_dead_reckoned=True, applied_span=(5.0, 5.5))
POSE = (-1.0, -2.0, -0.5, 5.9)


def test_with_pose_replaces_the_pose_and_keeps_every_other_field() -> None:
    want = dataclasses.replace(M, x=-1.0, y=-2.0, phi=-0.5, pose_stamp=5.9, pose_dead_reckoned=False)
    assert with_pose_reference(M, POSE) == want
    fast = with_pose(M, POSE)
    assert fast == want and type(fast) is Measurement
    assert fast.pose_dead_reckoned is False
    assert M.pose_dead_reckoned is True and M.x == 1.0  # the original is untouched


def test_a_measurement_subclass_takes_the_plain_copy() -> None:
    @dataclasses.dataclass(frozen=True)
    class Tagged(Measurement):
        tag: str = "t"

    m = Tagged(**{f.name: getattr(M, f.name) for f in dataclasses.fields(Measurement)}, tag="mine")
    out = with_pose(m, POSE)
    assert type(out) is Tagged and out.tag == "mine"
    assert (out.x, out.y, out.phi, out.pose_stamp, out.pose_dead_reckoned) == (-1.0, -2.0, -0.5, 5.9, False)
