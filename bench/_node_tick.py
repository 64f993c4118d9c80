"""The sim node's cost per control tick in process, on the package in --src: SimNode.tick() (physics, health
check, /clock, joint_states, body_poses, markers at their rates) against the bare World.tick() of the same
world, in alternating windows (the machine's load drifts alike for both). No DDS subscriber: this is the
node's own work. --moving: both follow the same endless sidewinding (actions 15-18 expanded from the joint
angles where the previous one ended) instead of lying straight at rest (36 contact points, ~3x the step
cost of a moving snake: the at-rest RTF is not what a commanded sim runs at). Prints one JSON object."""
from __future__ import annotations

import argparse
import json
import os
import sys
import time


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--src", required=True)
    parser.add_argument("--terrain", default="rubble")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--windows", type=int, default=6)
    parser.add_argument("--ticks", type=int, default=300, help="ticks per window")
    parser.add_argument("--moving", action="store_true", help="sidewinding instead of lying at rest")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a sim_node parameter (float), e.g. body_pose_rate=10")
    args = parser.parse_args()
    sys.path.insert(0, os.path.abspath(args.src))
    import rclpy
    from rclpy.parameter import Parameter
    from snake_sim_node.ros.sim_node import SimNode

    rclpy.init()
    extra = [Parameter(k, value=float(v)) for k, v in (item.split("=", 1) for item in args.param)]
    node = SimNode(parameter_overrides=[Parameter("terrain", value=args.terrain), Parameter("seed", value=args.seed),
                                        Parameter("real_time_factor", value=0.0)] + extra)
    world = node.world
    rows: list = []
    if args.moving:
        from snake_sim_node.core.expansion import expand
        spec, sidewind = world.spec, [15, 16, 17, 18]

        def next_row(*_):
            if not rows:   # the next sidewinding quarter from where the snake is
                action = spec.actions.get(sidewind[next_row.k % 4])
                next_row.k += 1
                rows.extend(expand(world.joint_angles(), action, spec.robot, spec.actions, spec.physics.control_rate))
            return rows.pop(0)
        next_row.k = 0
        node.follower.targets = next_row   # SimNode.tick asks the follower for each tick's targets
    cpu = {"node": 0.0, "bare": 0.0}
    wall = {"node": 0.0, "bare": 0.0}
    for w in range(args.windows):
        for kind in (("node", "bare") if w % 2 == 0 else ("bare", "node")):
            c, t = time.process_time(), time.perf_counter()
            if kind == "node":
                for _ in range(args.ticks):
                    node.tick()
            else:
                for _ in range(args.ticks):
                    world.tick(next_row() if args.moving else world.targets)
            cpu[kind] += time.process_time() - c
            wall[kind] += time.perf_counter() - t
    ticks = args.windows * args.ticks
    rate = world.spec.physics.control_rate
    out = {"src": args.src, "terrain": args.terrain, "seed": args.seed, "ticks_each": ticks, "moving": args.moving, "params": args.param,
           "load_average": os.getloadavg()[0],
           "node_cpu_us_per_tick": 1e6 * cpu["node"] / ticks, "bare_cpu_us_per_tick": 1e6 * cpu["bare"] / ticks,
           "node_rtf_cpu": ticks / rate / cpu["node"], "bare_rtf_cpu": ticks / rate / cpu["bare"],
           "node_rtf_wall": ticks / rate / wall["node"], "bare_rtf_wall": ticks / rate / wall["bare"]}
    node.destroy_node()
    rclpy.try_shutdown()
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
