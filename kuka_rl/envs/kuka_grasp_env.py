"""`KukaGraspEnv`: PyBullet's `KukaDiverseObjectEnv` task on the Gymnasium API, made fast.

Physics is the stock env's (pybullet 3.2.7 `kuka_diverse_object_gym_env.py`): time step 1/240 s,
150 solver iterations, gravity -10, action repeat 80, at most 8 actions, dv = 0.06, the same arm,
tray, table and plane, objects dropped at x = 0.4 + 0.3u, y = 0.3(u - 0.5), yaw = pi/2 + 0.3 pi u and
settled for 500 steps each, the scripted grasp (500 steps closing, 500 lifting) once the end
effector is at z <= 0.1, reward 1 when an object is above z = 0.2. The stock quirk that the last
allowed action runs a single simulation step (its loop breaks once `env_step >= maxSteps`) is kept.

Equal to the stock env, not just alike: for the same scene and actions the pre-grasp trajectory
and the reward are bitwise identical (`tests/envs/test_stock_equivalence.py`). Two details of the
stock code matter for that: its `useNullSpace = 21` selects the damped IK branch, and it computes
`dv * action` in the action's own dtype.

What this env does instead of the stock env's work (docs/environment.md has the measurements):

* The stock env rebuilds the world every reset and renders a 48x48 image every step. Here the
  world is built once (every motor reset to its home setting each episode) and the feature
  observation needs no camera.
* Grasp steps that cannot change the outcome are skipped: the closing phase when no object is
  within reach of the gripper, and the rest of the lift once no object can end above 0.2 m.
  `tests/envs/test_speedups.py` shows rewards and observations are identical with and without.

`physics="fast"` trades that equality for speed while training: fewer solver iterations, settling
only until the objects are at rest, a shorter close (`kuka_rl/envs/physics.py`); its success rates
match "exact" within sampling error on the same scenes (`bench/physics_fidelity.py`).
`physics="fast_randomized"` is "fast" with each object's mass and friction scaled at random per
episode, for training over varied dynamics. Evaluate under "exact".

The observation at the terminal step is taken when the grasp triggers (before the scripted
close and lift): it is where the policy chose to grasp, what GER and HER use as the final state,
and it does not depend on whether the futile grasp steps were skipped.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p
import pybullet_data
from gymnasium import spaces

from kuka_rl.envs import arm as arm_model
from kuka_rl.envs.arm import KukaArm
from kuka_rl.envs.objects import object_draws, object_mesh_vertices, object_urdf_path, resolve_object_ids
from kuka_rl.envs.physics import REST_CHECK_EVERY, PhysicsProfile, at_rest, resolve_physics
from kuka_rl.task import (  # the task spec: control, action tables, features (pybullet-free)
    ACTION_REPEAT,
    DA,
    DV,
    GRASP_HEIGHT,
    LIFT_SUCCESS_HEIGHT,
    MAX_OBJECTS,
    MAX_STEPS,
    TIME_STEP,
    compose_features,
    continuous_action_dim,
    convex_hull,
    discrete_actions,
    feature_bounds,
    feature_names,
    footprint_rectangle,
    relative_columns,
)
from kuka_rl.task import DROP_SPREAD as BLOCK_RANDOM

# Physics of the "exact" profile (the stock env's); kuka_rl/envs/physics.py holds every profile.
SOLVER_ITERATIONS = 150
GRAVITY = -10.0
DROP_HEIGHT = 0.15
SETTLE_STEPS = 500
GRASP_CLOSE_STEPS = 500
GRASP_LIFT_STEPS = 500
FINGER_OPEN = 0.3
#: Extra clearance around the gripper when deciding that a grasp cannot touch any object.
REACH_MARGIN = 0.03
#: The height map's rays (include_object_heightmap): their spacing (m), how far above the object's highest mesh point
#: they start and how far below it they end (m), and about how many there are at most (a 22 cm square box at 5 mm;
#: a bigger box gets a coarser grid).
HEIGHTMAP_RAY_SPACING = 0.005
RAY_START_ABOVE = 0.01
RAY_DEPTH = 0.3
MAX_RAYS = 2048
#: Objects further than this from the closed gripper cannot be carried by the lift.
HOLD_DISTANCE = 0.005
LIFT_CHECK_EVERY = 10
IMAGE_SIZE = 48
ACTION_TYPES = ("continuous", "discrete")
OBSERVATION_TYPES = ("features", "image")


class KukaGraspEnv(gym.Env):
    """Grasp one of `num_objects` random objects in a tray with a Kuka iiwa arm.

    Args:
        height_hack: every action also lowers the gripper by dv (the report's setting). Off, the
            policy controls the height: 4-D continuous / 9 discrete actions instead of 3-D / 7.
        action_type: "continuous" ((dx, dy, [dz,] da) in [-1, 1]) or "discrete".
        observation: "features" (see `feature_names`) or "image" (48x48 RGB as the stock env).
        objects: "default" (10 fixed training objects), "train100" (the first 100 of the train split),
            "train" (the 900-object train split), "mix" (the train split, half the episodes on the
            default ten), "mix_flat" (the mix, each other flat object drawn three times as often),
            "test" (the 100 held-out objects) or a list of training-split object ids.
        num_objects: objects dropped into the tray per episode (the stock default is 5; the
            report's per-object statistics use 1). Features describe the first one.
        include_object_yaw: add sin/cos of the object yaw relative to the gripper.
        include_object_footprint: add the object's footprint (the rectangle around its top-down
            silhouette, fitted to its mesh in its settled pose) relative to the gripper.
        include_object_silhouette: with the footprint, add the shape inside it (`kuka_rl.task.silhouette_features`
            of the convex hull of the mesh seen from above).
        include_object_height: with the footprint, add the height of the object's highest point relative to
            the end effector (`object_top_dz`: what a top-down depth camera sees).
        include_object_heightmap: with the footprint, add the object's top surface on a grid over the footprint
            (`kuka_rl.task.heightmap_features` of the points where vertical rays first hit the object's collision
            shape, `HEIGHTMAP_RAY_SPACING` apart: what a top-down depth camera with segmentation sees).
        skip_futile_grasp: skip grasp steps that cannot change the outcome (see module doc).
        physics: "exact" (the stock env's physics, bit for bit), "fast" (a cheaper training
            profile, statistically equal) or "fast_randomized" (fast, with each object's mass and
            friction drawn per episode; `kuka_rl.envs.physics.PROFILES`). A `PhysicsProfile`
            is accepted too, for benchmarks that try candidate settings.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 3}

    def __init__(
        self,
        *,
        height_hack: bool = True,
        action_type: str = "continuous",
        observation: str = "features",
        objects: str | Sequence[int] = "default",
        num_objects: int = 1,
        include_object_yaw: bool = False,
        include_object_footprint: bool = False,
        include_object_silhouette: bool = False,
        include_object_height: bool = False,
        include_object_heightmap: bool = False,
        skip_futile_grasp: bool = True,
        physics: str | PhysicsProfile = "exact",
        render_mode: str | None = None,
    ) -> None:
        self.physics = resolve_physics(physics)
        if action_type not in ACTION_TYPES:
            raise ValueError(f"unknown action_type {action_type!r}: expected one of {ACTION_TYPES}")
        if observation not in OBSERVATION_TYPES:
            raise ValueError(f"unknown observation {observation!r}: expected one of {OBSERVATION_TYPES}")
        if (isinstance(num_objects, bool) or not isinstance(num_objects, int | np.integer)
                or not 1 <= num_objects <= MAX_OBJECTS):
            raise ValueError(f"num_objects must be an integer in 1..{MAX_OBJECTS}, got {num_objects!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"unknown render_mode {render_mode!r}: expected None or 'rgb_array'")
        self.height_hack = bool(height_hack)
        self.action_type = action_type
        self.observation_type = observation
        self.object_ids = resolve_object_ids(objects)
        self._object_draws = object_draws(objects)
        self.num_objects = int(num_objects)
        self.include_object_yaw = bool(include_object_yaw)
        self.include_object_footprint = bool(include_object_footprint)
        self.include_object_silhouette = bool(include_object_silhouette)
        self.include_object_height = bool(include_object_height)
        self.include_object_heightmap = bool(include_object_heightmap)
        self.skip_futile_grasp = bool(skip_futile_grasp)
        self.render_mode = render_mode
        self.feature_names = feature_names(self.include_object_yaw, self.include_object_footprint,
                                           self.include_object_silhouette, self.include_object_height,
                                           self.include_object_heightmap)
        self._relative_columns = relative_columns(self.feature_names)

        if action_type == "discrete":
            self._discrete_table = discrete_actions(self.height_hack)
            self.action_space = spaces.Discrete(len(self._discrete_table))
        else:
            shape = (continuous_action_dim(self.height_hack),)
            self.action_space = spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float32)
        if observation == "image":
            self.observation_space = spaces.Box(0, 255, shape=(IMAGE_SIZE, IMAGE_SIZE, 3), dtype=np.uint8)
        else:
            low, high = feature_bounds(self.feature_names)
            self.observation_space = spaces.Box(low, high, dtype=np.float32)

        self._data_path = pybullet_data.getDataPath()
        self._client = p.connect(p.DIRECT)
        self._build_world()
        self._object_uids: list[int] = []
        self._episode_object_ids: list[int] = []
        self._env_step = 0
        self._attempted_grasp = False
        #: (end-effector position, gripper orientation, object position, object orientation) of the last observation
        self.observed_poses: tuple | None = None
        #: The footprint corners (4 x 2, world xy) of the last observation, with include_object_footprint
        self.observed_footprint: np.ndarray | None = None
        #: The silhouette's convex hull (M x 2, world xy) of the last observation, with include_object_silhouette
        self.observed_silhouette: np.ndarray | None = None
        #: The world z (float32, as a Point32 carries it) of the object's highest point in the last observation,
        #: with include_object_footprint; sim_node publishes it as the footprint polygon's z
        self.observed_top_z: float | None = None
        #: The object's top-surface points (N x 3 float32, world) of the last observation, with
        #: include_object_heightmap; sim_node publishes them as ``object_cloud``
        self.observed_cloud: np.ndarray | None = None
        self._mesh_vertices: dict[int, np.ndarray] = {}
        self._view_matrix = p.computeViewMatrixFromYawPitchRoll([0.23, 0.2, 0.54], 1.0, 245, -56, 0, 2)
        self._projection_matrix = p.computeProjectionMatrixFOV(20.0, 1.0, 0.01, 10.0)
        self.stats = {"grasps": 0, "closes_skipped": 0, "lifts_skipped": 0}
        #: Called after every physics step of `step()` and the grasp (kuka_rl.video renders frames there);
        #: it must not step the simulation.
        self.frame_hook: Callable[[], None] | None = None

    # ----------------------------------------------------------------------------------- world
    def _configure(self, client: int) -> None:
        p.setPhysicsEngineParameter(numSolverIterations=self.physics.solver_iterations,
                                    physicsClientId=client)
        p.setTimeStep(TIME_STEP, physicsClientId=client)
        p.loadURDF(f"{self._data_path}/plane.urdf", [0, 0, -1], physicsClientId=client)
        p.loadURDF(f"{self._data_path}/table/table.urdf", [0.5, 0.0, -0.82], [0, 0, 0, 1], physicsClientId=client)
        p.setGravity(0, 0, GRAVITY, physicsClientId=client)

    def _load_tray(self, client: int) -> int:
        return p.loadURDF(f"{self._data_path}/tray/tray.urdf", arm_model.TRAY_POSITION,
                          arm_model.TRAY_ORIENTATION, physicsClientId=client)

    def _build_world(self) -> None:
        """Same bodies, in the same order, as the stock reset."""
        self._configure(self._client)
        self.arm = KukaArm(self._client, self._data_path)
        self._tray_uid = self._load_tray(self._client)

    def sample_drops(self, rng: np.random.Generator) -> list[tuple[int, tuple, tuple]]:
        """A random scene, as the stock env draws it: pass it to `reset(options={"drops": ...})` to replay it."""
        drops = []
        for index in rng.integers(len(self._object_draws), size=self.num_objects):
            u = rng.random(3)
            position = (0.4 + BLOCK_RANDOM * u[0], BLOCK_RANDOM * (u[1] - 0.5), DROP_HEIGHT)
            orientation = p.getQuaternionFromEuler([0, 0, math.pi / 2 + BLOCK_RANDOM * math.pi * u[2]])
            drops.append((self._object_draws[index], position, orientation))
        return drops

    # ------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        drops = self.sample_drops(self.np_random)
        if options and "drops" in options:
            drops = self._validated_drops(options["drops"])
        self._settle(drops)
        self._episode_object_ids = [d[0] for d in drops]
        self._env_step = 0
        self._attempted_grasp = False
        features = self._features()
        return self._observation(features), self._info(features, grasp_success=False)

    def _validated_drops(self, drops) -> list[tuple[int, tuple, tuple]]:
        """`reset(options={"drops": [(object_id, (x, y, z), (qx, qy, qz, qw)), ...]})` replays a scene."""
        try:
            parsed = [(int(o), tuple(float(v) for v in pos), tuple(float(v) for v in orn)) for o, pos, orn in drops]
        except (TypeError, ValueError):
            raise ValueError("options['drops'] must be a list of (object_id, (x, y, z), (qx, qy, qz, qw))") from None
        if len(parsed) != self.num_objects:
            raise ValueError(f"options['drops'] has {len(parsed)} objects, the env places {self.num_objects}")
        for object_id, pos, orn in parsed:
            if object_id not in self.object_ids:
                raise ValueError(f"options['drops']: object {object_id} is not in this env's object set")
            if len(pos) != 3 or len(orn) != 4 or not np.all(np.isfinite(pos + orn)):
                raise ValueError(f"options['drops']: bad pose {pos} {orn} for object {object_id}")
        return parsed

    def _settle(self, drops: Sequence[tuple[int, tuple, tuple]]) -> None:
        """The stock reset's physics in the kept world: arm home, one step, each object dropped and settled.

        `go_home` also puts every motor back to its home setting: the world is kept, so settings from
        the last episode would otherwise leak into this one.
        """
        c = self._client
        for uid in self._object_uids:
            p.removeBody(uid, physicsClientId=c)
        self.arm.go_home()
        p.stepSimulation(physicsClientId=c)
        self._object_uids = []
        for object_id, position, orientation in drops:
            uid = p.loadURDF(object_urdf_path(object_id, self._data_path), position, orientation, physicsClientId=c)
            self._object_uids.append(uid)
            if self.physics.randomizes_objects:
                self._randomize_dynamics(uid)
            self._let_objects_settle()

    def _randomize_dynamics(self, uid: int) -> None:
        """Scale a fresh object's URDF mass and friction by the profile's random factors (each load starts from
        the URDF's values, so nothing accumulates over episodes)."""
        c = self._client
        mass, friction = p.getDynamicsInfo(uid, -1, physicsClientId=c)[:2]
        (m_low, m_high), (f_low, f_high) = self.physics.object_mass_scale, self.physics.object_friction_scale
        mass_scale = math.exp(self.np_random.uniform(math.log(m_low), math.log(m_high)))
        friction_scale = self.np_random.uniform(f_low, f_high)
        p.changeDynamics(uid, -1, mass=mass * mass_scale, lateralFriction=friction * friction_scale, physicsClientId=c)

    def _let_objects_settle(self) -> None:
        """`settle_steps` steps, or fewer where the profile settles until rest (two calm checks in a row)."""
        calm_checks = 0
        for step in range(1, self.physics.settle_steps + 1):
            p.stepSimulation(physicsClientId=self._client)
            if self.physics.settle_until_rest and step % REST_CHECK_EVERY == 0:
                calm_checks = calm_checks + 1 if self._objects_at_rest() else 0
                if calm_checks == 2:
                    return

    def _objects_at_rest(self) -> bool:
        return all(at_rest(*p.getBaseVelocity(uid, physicsClientId=self._client)) for uid in self._object_uids)

    def step(self, action):
        dx, dy, dz, da = self._decode_action(action)
        self._env_step += 1
        self.arm.apply_action(dx, dy, dz, da, FINGER_OPEN)
        for _ in range(ACTION_REPEAT):
            self._step_physics()
            if self._env_step >= MAX_STEPS:  # the stock loop breaks on termination
                break
        features = self._features()
        observation = self._observation(features)  # the state where the grasp is decided
        if self.arm.end_effector_position()[2] <= GRASP_HEIGHT:
            self._grasp()
            self._attempted_grasp = True
        reward = float(self._lifted())
        terminated = self._attempted_grasp or self._env_step >= MAX_STEPS
        return observation, reward, terminated, False, self._info(features, grasp_success=reward > 0)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._camera_image()
        return None

    @property
    def physics_client(self) -> int:
        """The PyBullet client id of this env's world (kuka_rl.video renders it)."""
        return self._client

    def close(self) -> None:
        client = getattr(self, "_client", None)
        if client is not None and p.isConnected(client):
            p.disconnect(client)
        self._client = None

    # ---------------------------------------------------------------------------- internals
    def _step_physics(self) -> None:
        p.stepSimulation(physicsClientId=self._client)
        if self.frame_hook is not None:
            self.frame_hook()

    def _decode_action(self, action) -> tuple[float, float, float, float]:
        if self.action_type == "discrete":
            if isinstance(action, np.ndarray) and action.shape in ((), (1,)):
                action = action.reshape(()).item()
            if isinstance(action, bool) or not isinstance(action, int | np.integer):
                raise ValueError(f"discrete action must be an integer, got {action!r}")
            if not 0 <= action < self.action_space.n:
                raise ValueError(f"discrete action {action} out of range 0..{self.action_space.n - 1}")
            move = self._discrete_table[int(action)]
            if self.height_hack:
                return DV * move[0], DV * move[1], -DV, DA * move[2]
            return DV * move[0], DV * move[1], DV * move[2], DA * move[3]
        a = np.asarray(action).reshape(-1)
        if not np.issubdtype(a.dtype, np.floating):
            if not np.issubdtype(a.dtype, np.number):
                raise ValueError(f"continuous action must be numeric, got {action!r}")
            a = a.astype(np.float64)
        # The action keeps its dtype: the stock env computes dv * action in it (float32 stays float32).
        if a.shape != self.action_space.shape:
            raise ValueError(f"continuous action must have shape {self.action_space.shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"continuous action has non-finite values: {a}")
        a = np.clip(a, -1.0, 1.0)
        if self.height_hack:
            return DV * a[0], DV * a[1], -DV, DA * a[2]
        return DV * a[0], DV * a[1], DV * a[2], DA * a[3]

    def _grasp(self) -> None:
        """The stock scripted grasp: close for 500 steps, then lift for 500 (or skip futile parts).

        The profile sets both lengths (`PhysicsProfile.grasp_close_steps`, `grasp_lift_steps`); "fast" closes in 100.
        """
        self.stats["grasps"] += 1
        if self.skip_futile_grasp and not self._object_within_reach():
            self.stats["closes_skipped"] += 1
            return
        finger_angle = FINGER_OPEN
        for _ in range(self.physics.grasp_close_steps):
            self.arm.apply_action(0, 0, 0, 0, finger_angle)
            self._step_physics()
            finger_angle = max(finger_angle - FINGER_OPEN / 100.0, 0.0)
        for step in range(self.physics.grasp_lift_steps):
            if self.skip_futile_grasp and step % LIFT_CHECK_EVERY == 0 and self._lift_cannot_succeed():
                self.stats["lifts_skipped"] += 1
                return
            self.arm.apply_action(0, 0, 0.001, 0, finger_angle)
            self._step_physics()
            finger_angle = max(finger_angle - FINGER_OPEN / 100.0, 0.0)

    def _gripper_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounding box of the gripper links (wrist flange down to the finger tips)."""
        boxes = [p.getAABB(self.arm.uid, link, physicsClientId=self._client)
                 for link in range(arm_model.GRIPPER_LINK, self.arm.num_joints)]
        return np.min([b[0] for b in boxes], axis=0), np.max([b[1] for b in boxes], axis=0)

    def _motion_pad(self, low: np.ndarray, high: np.ndarray) -> float:
        """How far any gripper point may still move while the arm holds its current target.

        The end effector still has to travel to its target, the wrist still has to turn to its
        angle (points at radius r sweep at most r times that angle), plus a margin for tilt.
        """
        ee = np.asarray(self.arm.end_effector_position())
        lag = float(np.linalg.norm(np.asarray(self.arm.end_effector_target) - ee))
        wrist = p.getJointState(self.arm.uid, arm_model.GRIPPER_LINK, physicsClientId=self._client)[0]
        corners = np.meshgrid([low[0] - ee[0], high[0] - ee[0]], [low[1] - ee[1], high[1] - ee[1]])
        radius = float(np.max(np.hypot(*corners)))
        return lag + radius * min(abs(self.arm.end_effector_angle - wrist), math.pi) + REACH_MARGIN

    def _object_within_reach(self) -> bool:
        """Could the closing (or lifting) gripper touch any object? Conservative box test.

        The fingers only close inwards, so during the close they stay inside the gripper box
        at its start, widened by `_motion_pad`; the lift only moves that box up. An object whose
        box meets neither can never be touched, so the grasp fails without simulating it.
        """
        low, high = self._gripper_box()
        pad = self._motion_pad(low, high)
        high = high + np.array([0.0, 0.0, 1.0])  # the lift sweeps the box upwards
        for uid in self._object_uids:
            o_low, o_high = p.getAABB(uid, physicsClientId=self._client)
            if np.all(np.asarray(o_high) >= low - pad) and np.all(np.asarray(o_low) <= high + pad):
                return True
        return False

    def _lift_cannot_succeed(self) -> bool:
        """Is the lift's failure already certain?

        True when no object touches the gripper and each is either wholly below the rising
        gripper's lowest point or beside it, and its ballistic apex stays below the success
        height: only gravity and the tray (no restitution) can then move it, and the gripper
        only moves up, so nothing can carry it above 0.2 m. (Contact alone is not enough: closed
        finger tips can hook an object they do not touch yet as they rise.)
        """
        c = self._client
        low, high = self._gripper_box()
        pad = self._motion_pad(low, high)
        for uid in self._object_uids:
            if p.getClosestPoints(self.arm.uid, uid, HOLD_DISTANCE, physicsClientId=c):
                return False
            o_low, o_high = (np.asarray(v) for v in p.getAABB(uid, physicsClientId=c))
            below = o_high[2] + pad < low[2]
            beside = bool(np.any(o_high[:2] + pad < low[:2]) or np.any(o_low[:2] - pad > high[:2]))
            if not (below or beside):
                return False
            z = p.getBasePositionAndOrientation(uid, physicsClientId=c)[0][2]
            vz = p.getBaseVelocity(uid, physicsClientId=c)[0][2]
            if z + max(vz, 0.0) ** 2 / (2.0 * -GRAVITY) > LIFT_SUCCESS_HEIGHT:
                return False
        return True

    def _lifted(self) -> bool:
        for uid in self._object_uids:
            if p.getBasePositionAndOrientation(uid, physicsClientId=self._client)[0][2] > LIFT_SUCCESS_HEIGHT:
                return True
        return False

    def _features(self) -> np.ndarray:
        c = self._client
        _, gripper_orientation = self.arm.gripper_pose()
        object_position, object_orientation = p.getBasePositionAndOrientation(self._object_uids[0], physicsClientId=c)
        end_effector_position = self.arm.end_effector_position()
        # what the features were composed from: sim_node publishes exactly these poses
        self.observed_poses = (end_effector_position, gripper_orientation, object_position, object_orientation)
        if self.include_object_footprint:
            points = self._mesh_points(object_position, object_orientation)
            self.observed_footprint = footprint_rectangle(points[:, :2])
            self.observed_top_z = float(np.float32(points[:, 2].max()))
            if self.include_object_silhouette:
                self.observed_silhouette = convex_hull(points[:, :2])
            if self.include_object_heightmap:
                self.observed_cloud = self._top_surface(self.observed_footprint, self.observed_top_z)
        return compose_features(
            end_effector_position, gripper_orientation, object_position, object_orientation,
            self._env_step, MAX_STEPS, self.include_object_yaw, self.observed_footprint, self.observed_silhouette,
            self.observed_top_z if self.include_object_height else None, self.observed_cloud,
        )

    def _top_surface(self, footprint: np.ndarray, top_z: float) -> np.ndarray:
        """Where vertical rays on a grid over the footprint's box first hit the first object (N x 3 float32,
        world): its top surface as a depth camera sees it. Rays start just above its highest mesh point, so
        the arm above it hides nothing; a finger over it would (as in a camera)."""
        low, high = footprint.min(axis=0) - HEIGHTMAP_RAY_SPACING, footprint.max(axis=0) + HEIGHTMAP_RAY_SPACING
        spacing = max(HEIGHTMAP_RAY_SPACING, math.sqrt(float(np.prod(high - low)) / MAX_RAYS))  # a coarser grid
        xs, ys = np.arange(low[0], high[0], spacing), np.arange(low[1], high[1], spacing)  # for a huge box
        grid = np.stack(np.meshgrid(xs, ys), axis=-1).reshape(-1, 2)
        start = np.column_stack([grid, np.full(len(grid), top_z + RAY_START_ABOVE)])
        end = np.column_stack([grid, np.full(len(grid), top_z - RAY_DEPTH)])
        hits = p.rayTestBatch(start.tolist(), end.tolist(), physicsClientId=self._client)
        uid = self._object_uids[0]
        points = [hit[3] for hit in hits if hit[0] == uid]
        return np.asarray(points, dtype=np.float32).reshape(-1, 3)

    def _mesh_points(self, position, orientation) -> np.ndarray:
        """The first object's mesh vertices in its current pose (N x 3, world); xy is its top-down silhouette."""
        object_id = self._episode_object_ids[0]
        if object_id not in self._mesh_vertices:
            vertices = object_mesh_vertices(object_id, self._data_path)
            self._mesh_vertices[object_id] = vertices[np.isfinite(vertices).all(axis=1)]
        vertices = self._mesh_vertices[object_id]
        if len(vertices) == 0:  # random_urdfs/168: every vertex is NaN, the body has no shape (it falls away)
            return np.asarray(position, dtype=np.float64)[None, :]
        rotation = np.asarray(p.getMatrixFromQuaternion(orientation)).reshape(3, 3)
        return vertices @ rotation.T + np.asarray(position)

    def _observation(self, features: np.ndarray):
        if self.observation_type == "image":
            return self._camera_image()
        return features

    def _camera_image(self) -> np.ndarray:
        _, _, rgba, _, _ = p.getCameraImage(IMAGE_SIZE, IMAGE_SIZE, self._view_matrix, self._projection_matrix,
                                            physicsClientId=self._client)
        return np.asarray(rgba, dtype=np.uint8).reshape(IMAGE_SIZE, IMAGE_SIZE, 4)[:, :, :3].copy()

    def _info(self, features: np.ndarray, grasp_success: bool) -> dict[str, Any]:
        return {
            "object_id": self._episode_object_ids[0],
            "object_ids": tuple(self._episode_object_ids),
            "grasp_success": bool(grasp_success),
            "grasp_attempted": self._attempted_grasp,
            "rel_x": float(features[self._relative_columns[0]]),
            "rel_y": float(features[self._relative_columns[1]]),
            "rel_z": float(features[self._relative_columns[2]]),
            "features": features,
            "step": self._env_step,
        }
