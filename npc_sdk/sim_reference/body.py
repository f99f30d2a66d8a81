"""The agent's body in the reference world: a pymunk circle moved by the runtime's controller.

Per tick: the world answers the support height under the feet, ``npc_sdk.runtime.controller`` (the
same controller hosts ship, never a copy) turns the command into velocity and height, pymunk moves
the body in x/y against the walls, and the resolved position and velocity go back to the controller.
"""

from __future__ import annotations

import math

import pymunk

from npc_sdk.anim_graph import AnimGraph
from npc_sdk.runtime.controller import CharacterController, ControllerOutput, ControllerParams
from npc_sdk.sim_reference.world import Obstacle, World

__all__ = ["AgentBody"]

AGENT = 1
STATIC = 2
OBSTACLE = 3


class AgentBody:
    """One agent in a world, with its own pymunk space of the world's faces.

    Args:
        world: the world (shared, read-only).
        params: controller parameters; the body's radius and height come from them.
        graph: the animation graph (default humanoid when None).
    """

    def __init__(
        self, world: World, params: ControllerParams | None = None, graph: AnimGraph | None = None
    ) -> None:
        self.world = world
        self.controller = CharacterController(params, graph)
        self.params = self.controller.params
        space = pymunk.Space()
        space.collision_slop = 0.002
        space.iterations = 10
        self.space = space
        self._zrange: dict[pymunk.Shape, tuple[float, float, float]] = {}
        static = space.static_body
        shapes = []
        for f in world.faces:
            seg = pymunk.Segment(static, (f.ax, f.ay), (f.bx, f.by), 0.0)
            seg.collision_type = STATIC
            seg.friction = 0.0
            seg.elasticity = 0.0
            self._zrange[seg] = (f.bottom, f.top, f.below)
            shapes.append(seg)
        space.add(*shapes)
        self.body = pymunk.Body(70.0, math.inf)
        self.shape = pymunk.Circle(self.body, self.params.body_radius)
        self.shape.collision_type = AGENT
        self.shape.friction = 0.0
        self.shape.elasticity = 0.0
        space.add(self.body, self.shape)
        space.on_collision(AGENT, STATIC, pre_solve=self._pre_solve)
        space.on_collision(AGENT, OBSTACLE, pre_solve=self._pre_solve)
        self.obstacles: tuple[Obstacle, ...] = ()
        self._obstacle_shapes: list[pymunk.Shape] = []
        self.touched_wall = False
        self._normals: list[tuple[float, float]] = []
        self._contact_z = 0.0

    def _pre_solve(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        first = arbiter.shapes[0] is self.shape
        other = arbiter.shapes[1] if first else arbiter.shapes[0]
        bottom, top, below = self._zrange[other]
        z = self._contact_z
        step = self.params.step_height
        if z + step < top and z + self.params.body_height > bottom and below + step < top:
            self.touched_wall = True
            n = arbiter.normal  # from shapes[0] to shapes[1]
            self._normals.append((n.x, n.y) if first else (-n.x, -n.y))
        else:
            arbiter.process_collision = False

    def set_obstacles(self, obstacles: tuple[Obstacle, ...]) -> None:
        """Replace the run-time obstacles (test phase)."""
        for s in self._obstacle_shapes:
            self.space.remove(s)
            del self._zrange[s]
        self._obstacle_shapes = []
        static = self.space.static_body
        for o in obstacles:
            poly = pymunk.Poly(static, [(o.x0, o.y0), (o.x1, o.y0), (o.x1, o.y1), (o.x0, o.y1)])
            poly.collision_type = OBSTACLE
            poly.friction = 0.0
            self._zrange[poly] = (o.bottom, o.top, -math.inf)
            self._obstacle_shapes.append(poly)
        if self._obstacle_shapes:
            self.space.add(*self._obstacle_shapes)
        self.obstacles = tuple(obstacles)

    def reset(self, x: float, y: float, z: float, yaw: float) -> ControllerOutput:
        self.body.position = (x, y)
        self.body.velocity = (0.0, 0.0)
        self.space.reindex_shapes_for_body(self.body)
        self.touched_wall = False
        self._normals = []
        return self.controller.reset(x, y, z, yaw)

    def support(self) -> float:
        c = self.controller
        return self.world.support_height(c.x, c.y, c.z, self.params.step_height, self.obstacles)

    def tick(self, command: int) -> ControllerOutput:
        """One fixed tick of ``params.tick`` seconds; the controller's output."""
        out = self.controller.step(command, self.support(), self.params.tick)
        self._collide()
        return out

    def advance(self, command: int) -> None:
        """:meth:`tick` without building the output (the env's loop reads the controller itself)."""
        self.controller.advance(command, self.support(), self.params.tick)
        self._collide()

    def _collide(self) -> None:
        c = self.controller
        x, y, resolved = self.physics_step(c.vx, c.vy, self.params.tick, c.z)
        if resolved is None:
            c.sync_planar(x, y)
        else:  # a wall stopped the body this tick: it keeps only the resolved velocity
            c.sync_planar(x, y, *resolved)

    def physics_step(
        self, vx: float, vy: float, dt: float, z: float
    ) -> tuple[float, float, tuple[float, float] | None]:
        """Move the body with planar velocity (vx, vy) for ``dt`` against the walls, its feet at ``z``.

        Returns the new (x, y), and the velocity the collisions left when a wall was touched (else
        None). A host that runs its own controller (the runtime) calls this directly.
        """
        self._contact_z = z
        # pymunk moves the body before it solves contacts, so a velocity into a wall would push the
        # body into it each tick: remove the into-wall part along last tick's contact normals.
        for nx, ny in self._normals:
            into = vx * nx + vy * ny
            if into > 0.0:
                vx -= into * nx
                vy -= into * ny
        self._normals = []
        self.body.velocity = (vx, vy)
        self.space.step(dt)
        x, y = self.body.position
        if self._normals:
            bvx, bvy = self.body.velocity
            return x, y, (bvx, bvy)
        return x, y, None

    @property
    def position(self) -> tuple[float, float, float]:
        c = self.controller
        return c.x, c.y, c.z
