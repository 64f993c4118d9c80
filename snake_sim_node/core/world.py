"""A PyBullet world: one snake on one terrain, in DIRECT mode, several per process.

The world is the unit the search clones: `save()` / `restore()` work in process (a child node starts
from its parent's saved state); `clone.snapshot()` / `clone.world_from_snapshot()` rebuild it in another process.
PyBullet's saved state leaves out the motor targets (bullet3 #4364), so the world keeps them itself
and re-sends them after every restore; sleeping is off because it breaks restores (#3993)."""
from __future__ import annotations

import functools
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from snake_sim_node.core.quiet import quiet_stdout

with quiet_stdout():
    import pybullet as pb
    from pybullet_utils.bullet_client import BulletClient

from snake_sim_node.core.expansion import expand
from snake_sim_node.core.readback import check_applied
from snake_sim_node.core.reward import Metrics, measure, prune_reason
from snake_sim_node.core.spec import WorldSpec
from snake_sim_node.core.terrain import Terrain


class PhysicsBlowup(RuntimeError):
    """The simulation produced non-finite or absurd values; the world must be reset."""


@dataclass
class SavedState:
    """A world state inside one process: PyBullet's state id plus what PyBullet does not save."""

    state_id: int
    targets: np.ndarray
    sim_time: float
    start_positions: np.ndarray
    steps: int
    _world: "World | None" = field(default=None, repr=False)

    def release(self) -> None:
        """Free PyBullet's copy of the state (states are not freed otherwise)."""
        if self._world is not None and self._world.connected:
            self._world.client.removeState(self.state_id)
        self._world = None


def _load_urdf(client: "BulletClient", urdf: str, **kwargs) -> int:
    """loadURDF of a URDF text: PyBullet reads a file, so it is written to a temporary one, removed once loaded
    (a file kept per process once stayed behind in the temp folder after every sim_node and worker)."""
    with tempfile.TemporaryDirectory(prefix="snake_atomic_urdf_") as folder:
        path = Path(folder) / "snake.urdf"
        path.write_text(urdf)
        return client.loadURDF(str(path), **kwargs)


class World:
    """One snake on one terrain. Joint vectors are in RobotModel.joint_names order."""

    def __init__(self, spec: WorldSpec):
        self.spec = spec
        robot, physics = spec.robot, spec.physics
        self.robot = robot
        with quiet_stdout():
            self.client = BulletClient(connection_mode=pb.DIRECT)
        self.connected = True
        c = self.client
        # The calls of every tick bound to this client once: BulletClient builds a functools.partial on each
        # attribute access (a few µs; a sim-node tick makes five such calls, a simulated action 30). The
        # same C functions with the same client id. stepSimulation stays looked up on the client (the
        # benchmarks time it there).
        bound = functools.partial(functools.partial, physicsClientId=c._client)
        self._set_motors, self._joint_states = bound(pb.setJointMotorControlArray), bound(pb.getJointStates)
        self._link_states, self._base_pose = bound(pb.getLinkStates), bound(pb.getBasePositionAndOrientation)
        self._base_velocity = bound(pb.getBaseVelocity)
        c.setPhysicsEngineParameter(fixedTimeStep=physics.time_step, numSolverIterations=physics.solver_iterations,
                                    deterministicOverlappingPairs=int(physics.deterministic_overlapping_pairs),
                                    enableFileCaching=0)
        c.setGravity(0, 0, physics.gravity)
        self._build_terrain(spec.terrain)
        self.snake = _load_urdf(c, robot.to_urdf(), basePosition=robot.start_positions()[0].tolist(),
                                flags=pb.URDF_USE_SELF_COLLISION | pb.URDF_USE_INERTIA_FROM_FILE)
        names = {c.getJointInfo(self.snake, j)[1].decode(): j for j in range(c.getNumJoints(self.snake))}
        self.joint_ids = [names[n] for n in robot.joint_names]
        # Body links: body_0 is the base (-1); body_i is the child link of joint_i_yaw.
        self.body_links = [-1] + [names[f"joint_{i}_yaw"] for i in range(1, robot.body_count)]
        self._configure_dynamics()
        check_applied(self)   # what PyBullet runs is what the config says, or the world is not built
        self._max_step = robot.max_velocity / physics.control_rate  # servo speed limit per control tick
        self._forces = [robot.max_torque] * robot.joint_count
        self._kp = [robot.position_gain] * robot.joint_count
        self._kd = [robot.velocity_gain] * robot.joint_count
        self.targets = np.zeros(robot.joint_count)
        self.sim_time = 0.0
        self.steps = 0
        self.apply_targets()
        # Settle onto the ground from the spawn clearance, then start the episode (and its clock) there.
        self.step(int(round(physics.settle_time / physics.time_step)))
        self.sim_time, self.steps = 0.0, 0
        self.start_positions = self.body_positions()
        self._initial = self.save()

    # --- construction -------------------------------------------------------------------------------
    def _build_terrain(self, terrain: Terrain) -> None:
        c = self.client
        friction = self.spec.robot.lateral_friction
        plane = c.createCollisionShape(pb.GEOM_PLANE)
        self.ground = c.createMultiBody(0, plane)
        c.changeDynamics(self.ground, -1, lateralFriction=friction)
        self.rocks = []
        for rock in terrain.rocks:
            half = [rock.size_x / 2, rock.size_y / 2, rock.height / 2]
            shape = c.createCollisionShape(pb.GEOM_BOX, halfExtents=half)
            body = c.createMultiBody(0, shape, basePosition=[rock.x, rock.y, rock.height / 2],
                                     baseOrientation=pb.getQuaternionFromEuler([0, 0, rock.yaw]))
            c.changeDynamics(body, -1, lateralFriction=friction)
            self.rocks.append(body)

    def _configure_dynamics(self) -> None:
        c, robot = self.client, self.spec.robot
        activation = pb.ACTIVATION_STATE_DISABLE_SLEEPING if self.spec.physics.disable_sleeping else pb.ACTIVATION_STATE_ENABLE_SLEEPING
        # Body-wide settings in a call of their own, on the base: PyBullet's activationState and
        # linearDamping / angularDamping setters take no link index and reset the call's link to the base,
        # so in one call with the contact settings every child link silently kept PyBullet's defaults
        # (lateral friction 0.5, no friction anchor) - issue 31. check_applied() reads every value back.
        c.changeDynamics(self.snake, -1, activationState=activation, linearDamping=0.0, angularDamping=0.0)
        for link in [-1] + list(range(c.getNumJoints(self.snake))):
            c.changeDynamics(self.snake, link, lateralFriction=robot.lateral_friction,
                             rollingFriction=robot.rolling_friction, spinningFriction=robot.spinning_friction,
                             restitution=robot.restitution, anisotropicFriction=list(robot.anisotropic_friction),
                             frictionAnchor=int(robot.friction_anchor))
        # Neighbouring bodies overlap at their joint by construction: never collide them.
        for a, b in zip(self.body_links, self.body_links[1:]):
            c.setCollisionFilterPair(self.snake, self.snake, a, b, 0)
        # The velocity motors PyBullet puts on every revolute joint are replaced by position control.

    def close(self) -> None:
        """Disconnect from PyBullet (a second call does nothing)."""
        if self.connected:
            self.client.disconnect()
            self.connected = False

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- state ----------------------------------------------------------------------------------------
    def joint_angles(self) -> np.ndarray:
        """Current joint angles (rad), in joint order."""
        return np.array([s[0] for s in self._joint_states(self.snake, self.joint_ids)])

    def joint_velocities(self) -> np.ndarray:
        """Current joint velocities (rad/s), in joint order."""
        return np.array([s[1] for s in self._joint_states(self.snake, self.joint_ids)])

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(joint_angles(), joint_velocities()) from one PyBullet call (the sim node's every tick)."""
        states = self._joint_states(self.snake, self.joint_ids)
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def body_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """(positions (10, 3), quaternions (10, 4) as x, y, z, w) of the body centres."""
        base_pos, base_orn = self._base_pose(self.snake)
        # computeForwardKinematics: link frames are stale right after a restore until the next step
        states = self._link_states(self.snake, self.body_links[1:], computeForwardKinematics=1)
        positions = np.array([base_pos] + [s[0] for s in states])
        quats = np.array([base_orn] + [s[1] for s in states])
        return positions, quats

    def body_positions(self) -> np.ndarray:
        """(bodies, 3) centres of the snake's bodies."""
        return self.body_poses()[0]

    def metrics(self) -> Metrics:
        """y_min, c_pairwise and reward of the current state against the episode start."""
        return measure(self.body_positions(), self.start_positions, self.joint_angles(), self.spec.reward)

    def prune_reason(self, root_mean_y: float) -> str | None:
        """The first pruning rule the current state breaks (reward.prune_reason), or None."""
        positions = self.body_positions()
        return prune_reason(positions, self.joint_angles(), float(np.mean(positions[:, 1])), root_mean_y,
                            self.spec.reward, self.robot)

    def check_health(self) -> tuple[np.ndarray, np.ndarray]:
        """Raise PhysicsBlowup when a pose or velocity is non-finite or beyond the configured bounds; else
        return the body poses it read, equal to body_poses() (one getLinkStates call gives poses and
        velocities: the sim node checks and publishes every tick from the same reading)."""
        base_pos, base_orn = self._base_pose(self.snake)
        states = self._link_states(self.snake, self.body_links[1:], computeLinkVelocity=1, computeForwardKinematics=1)
        positions = np.array([base_pos] + [s[0] for s in states])
        quats = np.array([base_orn] + [s[1] for s in states])
        velocities = np.array([self._base_velocity(self.snake)[0]] + [s[6] for s in states])
        physics = self.spec.physics
        # (array methods, not the np.* wrappers: this runs every sim-node tick and every search simulation)
        if not (np.isfinite(positions).all() and np.isfinite(quats).all() and np.isfinite(velocities).all()):
            raise PhysicsBlowup("non-finite body pose or velocity")
        farthest = np.abs(positions).max()
        if farthest > physics.blowup_max_abs_position:
            raise PhysicsBlowup(f"a body left the field (|position| {farthest:.1f} m)")
        # the largest body speed: np.linalg.norm(velocities, axis=1)'s arithmetic, without its checks
        speed = float(np.sqrt((velocities * velocities).sum(axis=1)).max())
        if speed > physics.blowup_max_speed:
            raise PhysicsBlowup(f"a body moves at {speed:.1f} m/s")
        return positions, quats

    # --- stepping -------------------------------------------------------------------------------------
    def apply_targets(self) -> None:
        """Send the held targets to PyBullet's motors (needed again after every restore)."""
        self._set_motors(self.snake, self.joint_ids, pb.POSITION_CONTROL, targetPositions=self.targets.tolist(),
                         forces=self._forces, positionGains=self._kp, velocityGains=self._kd)

    def command(self, targets: np.ndarray) -> None:
        """Set joint targets for the next control tick, rate-limited like a servo (max_velocity)."""
        wanted = np.asarray(targets, dtype=float)
        # np.clip's arithmetic (the clip ufunc: max, then min, NaN kept) without its Python wrapper
        self.targets = self.targets + np.minimum(np.maximum(wanted - self.targets, -self._max_step), self._max_step)
        self.apply_targets()

    def step(self, n: int = 1) -> None:
        """n raw physics steps with the current targets."""
        step = self.client.stepSimulation
        for _ in range(n):
            step()
        self.steps += n
        self.sim_time += n * self.spec.physics.time_step

    def tick(self, targets: np.ndarray) -> None:
        """One control tick: command, then the physics steps of one control period."""
        self.command(targets)
        self.step(self.spec.physics.substeps)

    def run_action(self, action_id: int, on_tick: Callable[["World"], None] | None = None) -> Metrics:
        """Expand an atomic action from the current joint angles and execute it; returns the metrics after.
        `on_tick(world)`, if given, runs after every control tick (e.g. to record poses)."""
        action = self.spec.actions.get(action_id)
        stream = expand(self.joint_angles(), action, self.robot, self.spec.actions, self.spec.physics.control_rate)
        for row in stream:
            self.tick(row)
            if on_tick is not None:
                on_tick(self)
        return self.metrics()

    def run_sequence(self, action_ids: list[int]) -> list[Metrics]:
        """run_action for each id in turn; the metrics after each."""
        return [self.run_action(a) for a in action_ids]

    def hold(self, seconds: float) -> None:
        """Keep the current targets for some simulated time."""
        ticks = int(round(seconds * self.spec.physics.control_rate))
        for _ in range(ticks):
            self.tick(self.targets)

    # --- clone ----------------------------------------------------------------------------------------
    def save(self) -> SavedState:
        """An in-process SavedState of the current state (restore() returns to it)."""
        return SavedState(self.client.saveState(), self.targets.copy(), self.sim_time,
                          self.start_positions.copy(), self.steps, self)

    def restore(self, saved: SavedState) -> None:
        """Return to a state saved by save() in this process."""
        self.client.restoreState(saved.state_id)
        self.targets = saved.targets.copy()
        self.sim_time = saved.sim_time
        self.steps = saved.steps
        self.start_positions = saved.start_positions.copy()
        self.apply_targets()   # motor targets are not part of PyBullet's state

    def reset(self) -> None:
        """Back to the episode start."""
        self.restore(self._initial)

    def begin_episode(self) -> None:
        """Make the current state the episode start (y_min is measured from here)."""
        self.start_positions = self.body_positions()

    def bullet_state(self) -> bytes:
        """PyBullet's full state as .bullet bytes (unique file name: bullet3 #4315)."""
        with tempfile.TemporaryDirectory(prefix="snake_atomic_") as tmp:
            path = os.path.join(tmp, f"state_{os.getpid()}_{time.monotonic_ns()}.bullet")
            self.client.saveBullet(path)
            return Path(path).read_bytes()

    def load_bullet_state(self, data: bytes) -> None:
        """Restore PyBullet's state from the bytes of a .bullet file (a snapshot's)."""
        with tempfile.TemporaryDirectory(prefix="snake_atomic_") as tmp:
            path = os.path.join(tmp, f"state_{os.getpid()}_{time.monotonic_ns()}.bullet")
            Path(path).write_bytes(data)
            self.client.restoreState(fileName=path)
