"""What inverse kinematics of tool poses costs: `python bench/poses.py [--repeats 10] [--counts 48,1000]`.

Per count: a smooth joint path of the Gen3 6-DOF (elbow and wrist bent, away from singularities) turned into tool
poses by forward kinematics, then solved back by `core.poses.joint_waypoints` from the first configuration as the
seed, `--repeats` times. Prints the median and the range of the solve time, and the largest joint difference from
the path the poses came from (each solution is within 1e-4 m and 1e-3 rad of its pose; the joints may differ more).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial.transform import Rotation
from trajplan.core.poses import PoseTargets, joint_waypoints
from trajplan.core.robot import load_profile


def smooth_path(count: int) -> np.ndarray:
    """(count, 6) joint angles [rad] of one sweep: every joint moves by at most 1.2 rad along a sine."""
    s = np.linspace(0.0, 1.0, count)[:, None]
    base = np.array([0.0, 0.4, 1.4, 0.0, 1.2, 0.0])
    sweep = np.array([1.2, 0.5, 0.6, 1.0, 0.5, 1.2])
    return base + sweep * np.sin(np.pi * s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--counts", default="48,1000")
    args = parser.parse_args()
    profile = load_profile("kinova_gen3_6dof")
    print("| poses | median ms | min–max ms | largest joint difference from the source path rad |")
    print("|---|---|---|---|")
    for count in (int(x) for x in args.counts.split(",")):
        path = smooth_path(count)
        poses = []
        for angles in path:
            placement = profile.forward_kinematics(angles)
            poses.append({"position": placement.translation.tolist(),
                          "orientation": Rotation.from_matrix(placement.rotation).as_quat().tolist()})
        targets = PoseTargets.create(profile, poses, path[0].tolist(), max_poses=count)
        times, error = [], 0.0
        for _ in range(args.repeats):
            began = time.perf_counter()
            solved = joint_waypoints(profile, targets)
            times.append((time.perf_counter() - began) * 1e3)
            error = max(error, float(np.max(np.abs(solved - path))))
        print(f"| {count} | {np.median(times):.1f} | {min(times):.1f}–{max(times):.1f} | {error:.2e} |", flush=True)


if __name__ == "__main__":
    main()
