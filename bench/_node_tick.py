"""The sim node's cost per control tick in process, on the package in --src: SimNode.tick() (physics, health
check, /clock, joint_states, body_poses, markers at their rates) against the bare World.tick() of the same
world, in alternating windows (the machine's load drifts alike for both). No DDS subscriber: this is the
node's own work. Prints one JSON object."""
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
    args = parser.parse_args()
    sys.path.insert(0, os.path.abspath(args.src))
    import rclpy
    from rclpy.parameter import Parameter
    from snake_sim_node.ros.sim_node import SimNode

    rclpy.init()
    node = SimNode(parameter_overrides=[Parameter("terrain", value=args.terrain), Parameter("seed", value=args.seed),
                                        Parameter("real_time_factor", value=0.0)])
    world = node.world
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
                    world.tick(world.targets)
            cpu[kind] += time.process_time() - c
            wall[kind] += time.perf_counter() - t
    ticks = args.windows * args.ticks
    rate = world.spec.physics.control_rate
    out = {"src": args.src, "terrain": args.terrain, "seed": args.seed, "ticks_each": ticks,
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
