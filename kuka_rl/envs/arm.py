"""The Kuka iiwa + WSG50 arm, ported from `pybullet_envs/bullet/kuka.py` (pybullet 3.2.7).

Ported rather than imported: `pybullet_envs` imports the retired `gym` package. Every constant, the
inverse-kinematics call, the workspace clamp and the motor gains are kept as in the stock file, so
the same commands move the same arm. The port only adds a physics-client id (several worlds per
process) and names.
"""

from __future__ import annotations

import math
import os

import pybullet as p

ARM_SDF = "kuka_iiwa/kuka_with_gripper2.sdf"
END_EFFECTOR_LINK = 6  # the IK target and the link whose height triggers the grasp
GRIPPER_LINK = 7
NUM_ARM_JOINTS = 7
#: Joint positions the stock arm is reset to (14 joints: 7 arm, 7 gripper).
HOME_JOINT_POSITIONS = (
    0.006418, 0.413184, -0.011401, -1.589317, 0.005379, 1.137684, -0.006539, 0.000048,
    -0.299912, 0.000000, -0.000043, 0.299960, 0.000000, -0.000200,
)
HOME_END_EFFECTOR_POS = (0.537, 0.0, 0.5)
#: Workspace clamp of the end-effector target (x and y only; z is unclamped as in the stock file).
X_LIMITS = (0.50, 0.65)
Y_LIMITS = (-0.17, 0.22)
MAX_VELOCITY = 0.35
MAX_FORCE = 200.0
FINGER_A_FORCE = 2.0
FINGER_B_FORCE = 2.5
FINGER_TIP_FORCE = 2.0
# The stock file sets `useNullSpace = 21`, not 1, so its null-space limits are never used: its IK is
# the damped branch (`calculateInverseKinematics(..., pos, orn, jointDamping=jd)`), reproduced here.
JOINT_DAMPING = [0.00001] * 14
DOWN_ORIENTATION = p.getQuaternionFromEuler([0, -math.pi, 0])
BASE_POSITION = (-0.1, 0.0, 0.07)
TRAY_POSITION = (0.64, 0.075, -0.19)
TRAY_ORIENTATION = (0.0, 0.0, 1.0, 0.0)


class KukaArm:
    """Cartesian end-effector control by IK, exactly as the stock `Kuka` class does it."""

    def __init__(self, client: int, data_path: str) -> None:
        self.client = client
        self.uid = p.loadSDF(os.path.join(data_path, ARM_SDF), physicsClientId=client)[0]
        p.resetBasePositionAndOrientation(self.uid, BASE_POSITION, (0, 0, 0, 1), physicsClientId=client)
        self.num_joints = p.getNumJoints(self.uid, physicsClientId=client)
        self.joint_names = tuple(
            p.getJointInfo(self.uid, j, physicsClientId=client)[1].decode() for j in range(self.num_joints)
        )
        self.end_effector_target = list(HOME_END_EFFECTOR_POS)
        self.end_effector_angle = 0.0
        self.go_home()

    def go_home(self) -> None:
        """Reset joints and holding motors to the stock home pose."""
        for j, q in enumerate(HOME_JOINT_POSITIONS):
            p.resetJointState(self.uid, j, q, physicsClientId=self.client)
            p.setJointMotorControl2(
                self.uid, j, p.POSITION_CONTROL, targetPosition=q, force=MAX_FORCE, physicsClientId=self.client
            )
        self.reset_controller()

    def reset_controller(self) -> None:
        """Reset the Cartesian target the IK tracks (the arm state itself is restored elsewhere)."""
        self.end_effector_target = list(HOME_END_EFFECTOR_POS)
        self.end_effector_angle = 0.0

    def apply_action(self, dx: float, dy: float, dz: float, da: float, finger_angle: float) -> None:
        """Move the end-effector target by (dx, dy, dz), rotate the wrist by da, set the fingers."""
        c = self.client
        target = self.end_effector_target
        target[0] = min(max(target[0] + dx, X_LIMITS[0]), X_LIMITS[1])
        target[1] = min(max(target[1] + dy, Y_LIMITS[0]), Y_LIMITS[1])
        target[2] = target[2] + dz
        self.end_effector_angle += da
        joint_poses = p.calculateInverseKinematics(
            self.uid, END_EFFECTOR_LINK, target, DOWN_ORIENTATION, jointDamping=JOINT_DAMPING, physicsClientId=c,
        )
        for j in range(END_EFFECTOR_LINK + 1):
            p.setJointMotorControl2(
                bodyUniqueId=self.uid, jointIndex=j, controlMode=p.POSITION_CONTROL,
                targetPosition=joint_poses[j], targetVelocity=0, force=MAX_FORCE,
                maxVelocity=MAX_VELOCITY, positionGain=0.3, velocityGain=1, physicsClientId=c,
            )
        p.setJointMotorControl2(self.uid, 7, p.POSITION_CONTROL, targetPosition=self.end_effector_angle,
                                force=MAX_FORCE, physicsClientId=c)
        p.setJointMotorControl2(self.uid, 8, p.POSITION_CONTROL, targetPosition=-finger_angle,
                                force=FINGER_A_FORCE, physicsClientId=c)
        p.setJointMotorControl2(self.uid, 11, p.POSITION_CONTROL, targetPosition=finger_angle,
                                force=FINGER_B_FORCE, physicsClientId=c)
        p.setJointMotorControl2(self.uid, 10, p.POSITION_CONTROL, targetPosition=0,
                                force=FINGER_TIP_FORCE, physicsClientId=c)
        p.setJointMotorControl2(self.uid, 13, p.POSITION_CONTROL, targetPosition=0,
                                force=FINGER_TIP_FORCE, physicsClientId=c)

    def end_effector_position(self) -> tuple[float, float, float]:
        return p.getLinkState(self.uid, END_EFFECTOR_LINK, physicsClientId=self.client)[0]

    def gripper_pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        state = p.getLinkState(self.uid, GRIPPER_LINK, physicsClientId=self.client)
        return state[0], state[1]

    def joint_positions(self) -> list[float]:
        return [s[0] for s in p.getJointStates(self.uid, range(self.num_joints), physicsClientId=self.client)]
