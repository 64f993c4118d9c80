"""Physical-sanity measurements of a World: kinetic energy, centre of mass, settling, a push, gait speed.

Pure functions over a real World (no rclpy). tests/test_physics_sanity.py asserts bounds on them and
bench/physics_sanity.py writes the measured values, for the shipped model and the earlier one side by side,
to docs/physics.md. A distance the planner is paid for must come from the snake pushing on the ground:
these are the checks that say it does."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from snake_sim_node.core.world import World


def _links(world: World) -> list[int]:
    return [-1] + list(range(world.client.getNumJoints(world.snake)))


def _mass_and_inertia(world: World) -> list[tuple[float, np.ndarray]]:
    c = world.client
    return [(info[0], np.asarray(info[2])) for info in (c.getDynamicsInfo(world.snake, link) for link in _links(world))]


def _link_states(world: World) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    """(COM position, orientation quaternion, linear velocity, angular velocity) of every link, base first."""
    c = world.client
    base_pos, base_orn = c.getBasePositionAndOrientation(world.snake)
    base_lin, base_ang = c.getBaseVelocity(world.snake)
    rows = [(np.asarray(base_pos), np.asarray(base_orn), np.asarray(base_lin), np.asarray(base_ang))]
    links = list(range(c.getNumJoints(world.snake)))
    for s in c.getLinkStates(world.snake, links, computeLinkVelocity=1, computeForwardKinematics=1):
        rows.append((np.asarray(s[0]), np.asarray(s[1]), np.asarray(s[6]), np.asarray(s[7])))
    return rows


def kinetic_energy(world: World) -> float:
    """Total kinetic energy (J) of every link of the snake: translation of its COM plus rotation."""
    total = 0.0
    for (mass, inertia), (_, quat, lin, ang) in zip(_mass_and_inertia(world), _link_states(world)):
        rot = np.asarray(world.client.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
        local = rot.T @ ang                      # angular velocity in the link's principal (inertia) frame
        total += 0.5 * mass * float(lin @ lin) + 0.5 * float(local @ (inertia * local))
    return total


def potential_energy(world: World) -> float:
    """Gravitational potential energy (J) of the snake above z = 0."""
    g = -world.spec.physics.gravity
    return float(sum(m * g * state[0][2] for (m, _), state in zip(_mass_and_inertia(world), _link_states(world))))


def mechanical_energy(world: World) -> float:
    """Kinetic plus gravitational potential energy (J): what held motors and friction may only take away."""
    return kinetic_energy(world) + potential_energy(world)


def centre_of_mass(world: World) -> np.ndarray:
    """The snake's centre of mass (3,) in the world frame."""
    masses = np.array([m for m, _ in _mass_and_inertia(world)])
    positions = np.array([s[0] for s in _link_states(world)])
    return masses @ positions / masses.sum()


@dataclass(frozen=True)
class Settling:
    """What a snake does while it holds still: how far its COM moves over the last `window_s` seconds and
    how its kinetic energy evolves (sampled every control tick)."""

    com_travel_m: float          # |COM(end) - COM(end - window)|
    com_path_m: float            # length of the COM's path over the window (catches a back-and-forth)
    energy_window_start_j: float
    energy_end_j: float
    energy_window_max_j: float

    @property
    def energy_grew(self) -> bool:
        """True when the energy at the end is above the window's start (the world is not settling)."""
        return self.energy_end_j > self.energy_window_start_j


def settle(world: World, seconds: float = 10.0, window_s: float = 5.0, relax: bool = True) -> Settling:
    """Relax (action 0 streamed again and again) or hold the targets for `seconds`; measure the last window."""
    rate = world.spec.physics.control_rate
    ticks = int(round(seconds * rate))
    window = int(round(window_s * rate))
    relax_id = world.spec.actions.by_name("relax").id
    coms, energies = [], []
    done = 0
    while done < ticks:
        if relax:
            n = [0]

            def record(w: World, n: list[int] = n) -> None:
                n[0] += 1
                if done + n[0] > ticks - window - 1:
                    coms.append(centre_of_mass(w))
                    energies.append(kinetic_energy(w))
            world.run_action(relax_id, on_tick=record)
            done += n[0]
        else:
            world.tick(world.targets)
            done += 1
            if done > ticks - window - 1:
                coms.append(centre_of_mass(world))
                energies.append(kinetic_energy(world))
    coms_a, energies_a = np.array(coms), np.array(energies)
    return Settling(com_travel_m=float(np.linalg.norm(coms_a[-1] - coms_a[0])),
                    com_path_m=float(np.sum(np.linalg.norm(np.diff(coms_a, axis=0), axis=1))),
                    energy_window_start_j=float(energies_a[0]), energy_end_j=float(energies_a[-1]),
                    energy_window_max_j=float(energies_a.max()))


def held_energy(world: World, seconds: float = 3.0, after_s: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(kinetic, mechanical) energy at every control tick while the targets are held, from `after_s` on.
    Kinetic energy alone may rise for a real reason (a held pose tipping over turns height into speed);
    mechanical energy may not: held position motors and friction only dissipate."""
    rate = world.spec.physics.control_rate
    kinetic, mechanical = [], []
    for k in range(int(round(seconds * rate))):
        world.tick(world.targets)
        if (k + 1) / rate >= after_s:
            ke = kinetic_energy(world)
            kinetic.append(ke)
            mechanical.append(ke + potential_energy(world))
    return np.array(kinetic), np.array(mechanical)


def energy_rise(energies: np.ndarray) -> float:
    """The largest rise of the kinetic energy over any later moment: max_j>i (E_j - E_i), 0 when it only falls."""
    running_min = np.minimum.accumulate(energies)
    return float(np.max(energies - running_min))


def push(world: World, lateral_speed: float = 0.2, seconds: float = 1.0) -> tuple[float, float]:
    """Give the (relaxed) snake a lateral velocity and hold its targets: (speed of its COM after `seconds`,
    distance its COM slid)."""
    c = world.client
    c.resetBaseVelocity(world.snake, linearVelocity=[0.0, lateral_speed, 0.0], angularVelocity=[0.0, 0.0, 0.0])
    for j in range(c.getNumJoints(world.snake)):          # every link moves with the base (joints at rest)
        c.resetJointState(world.snake, j, c.getJointState(world.snake, j)[0], 0.0)
    start = centre_of_mass(world)
    rate = world.spec.physics.control_rate
    ticks = int(round(seconds * rate))
    previous = start
    for _ in range(ticks):
        previous = centre_of_mass(world)
        world.tick(world.targets)
    now = centre_of_mass(world)
    speed = float(np.linalg.norm(now - previous) * rate)
    return speed, float(np.linalg.norm(now - start))


def lateral_travel(world: World, action_ids: list[int]) -> float:
    """Lateral (+y) travel of the COM over a sequence of actions."""
    start = centre_of_mass(world)[1]
    for a in action_ids:
        world.run_action(a)
    return float(centre_of_mass(world)[1] - start)
