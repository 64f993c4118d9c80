"""The graph's names and the QoS of every topic, chosen on purpose in one place.


| topic | type | QoS | why |
|---|---|---|---|
| `/clock` | rosgraph_msgs/Clock | best effort, keep last 1 | what rclpy's time source subscribes with; only the newest time matters |
| `joint_states` | sensor_msgs/JointState | reliable, keep last 10, volatile | the ROS convention; the executor expands from them |
| `body_poses` | geometry_msgs/PoseArray | reliable, keep last 10 | same stream as joint states, recorded |
| `markers` | visualization_msgs/MarkerArray | reliable, keep last 1, transient local | the snake bodies; a late viewer sees the snake at once |
| `terrain_markers` | visualization_msgs/MarkerArray | reliable, keep last 1, transient local | the terrain, published once: latched, one publisher |
| `robot_description` | std_msgs/String | reliable, keep last 1, transient local | the ROS convention (robot_state_publisher) |
| `joint_commands` | trajectory_msgs/JointTrajectory | reliable, keep last 10 | no set-point may be lost silently |
| `atomic_action` | std_msgs/Int32 | reliable, keep last 100 | the executor takes every waiting id each callback and queues them; what a burst overwrites in DDS before that is counted from the publisher's sequence numbers (`lost` on action_status; issue 15, item 14) |
| `action_status` | std_msgs/String | reliable, keep last 100 | every event counts (the planner waits for `done`) |
| `plan` | std_msgs/String | reliable, keep last 1, transient local | a late subscriber gets the current plan |
| `planner_status` | std_msgs/String | reliable, keep last 10 | progress |
| `/diagnostics` | diagnostic_msgs/DiagnosticArray | reliable, keep last 10 | physics blow-ups, resets, late commands |
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

NAMESPACE = "snake"



SIM_DIAGNOSTIC_NAME = "snake/sim_node"   # its /diagnostics status: blow-ups, and every reset (values: event=reset)
# ... and every command that reached the robot late (values: event=late_command, late_commands=<count so far>)
SIM_LATE_EVENT = "late_command"



FRAME = "world"



def _qos(depth: int, latched: bool = False, reliable: bool = True) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)



QOS = {
    "/clock": _qos(1, reliable=False),
    "joint_states": _qos(10),
    "body_poses": _qos(10),
    "markers": _qos(1, latched=True),
    "terrain_markers": _qos(1, latched=True),
    "robot_description": _qos(1, latched=True),
    "joint_commands": _qos(10),
    "atomic_action": _qos(100),
    "action_status": _qos(100),
    "plan": _qos(1, latched=True),
    "planner_status": _qos(10),
    "/diagnostics": _qos(10),
}



# A joint command larger than this (serialized) is refused before it is decoded: a whole action in trajectory
# mode is ~30 points (~5 kB); 2 MiB is ~12,000 points of 18 positions.
MAX_COMMAND_BYTES = 2 * 1024 * 1024

