"""The skeleton of Anny's `game_engine` rig: joint names, parents and the IMoS joint groups.

These are facts of the rig (53 bones, Unreal-mannequin names); a test checks them against Anny.
Every other module imports them from here.
"""

from __future__ import annotations

JOINT_NAMES: tuple[str, ...] = (
    "Root", "pelvis", "spine_01", "spine_02", "spine_03",
    "clavicle_l", "upperarm_l", "lowerarm_l", "hand_l",
    "index_01_l", "index_02_l", "index_03_l", "middle_01_l", "middle_02_l", "middle_03_l",
    "pinky_01_l", "pinky_02_l", "pinky_03_l", "ring_01_l", "ring_02_l", "ring_03_l",
    "thumb_01_l", "thumb_02_l", "thumb_03_l",
    "clavicle_r", "upperarm_r", "lowerarm_r", "hand_r",
    "index_01_r", "index_02_r", "index_03_r", "middle_01_r", "middle_02_r", "middle_03_r",
    "pinky_01_r", "pinky_02_r", "pinky_03_r", "ring_01_r", "ring_02_r", "ring_03_r",
    "thumb_01_r", "thumb_02_r", "thumb_03_r",
    "neck_01", "head",
    "thigh_l", "calf_l", "foot_l", "ball_l", "thigh_r", "calf_r", "foot_r", "ball_r",
)

PARENTS: tuple[int, ...] = (
    -1, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 8, 12, 13, 8, 15, 16, 8, 18, 19, 8, 21, 22,
    4, 24, 25, 26, 27, 28, 29, 27, 31, 32, 27, 34, 35, 27, 37, 38, 27, 40, 41,
    4, 43, 1, 45, 46, 47, 1, 49, 50, 51,
)

NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

# The IMoS split (the paper's SMPL-X arms / body / fingers), on this rig.
ARM_JOINTS: tuple[str, ...] = ("upperarm_l", "lowerarm_l", "hand_l", "upperarm_r", "lowerarm_r", "hand_r")
BODY_JOINTS: tuple[str, ...] = (
    "pelvis", "spine_01", "spine_02", "spine_03", "clavicle_l", "clavicle_r", "neck_01", "head",
    "thigh_l", "calf_l", "foot_l", "ball_l", "thigh_r", "calf_r", "foot_r", "ball_r",
)
FINGER_NAMES: tuple[str, ...] = ("thumb", "index", "middle", "ring", "pinky")
FINGER_JOINTS_L: tuple[str, ...] = tuple(f"{f}_{i:02d}_l" for f in FINGER_NAMES for i in (1, 2, 3))
FINGER_JOINTS_R: tuple[str, ...] = tuple(f"{f}_{i:02d}_r" for f in FINGER_NAMES for i in (1, 2, 3))
FINGER_JOINTS: tuple[str, ...] = FINGER_JOINTS_L + FINGER_JOINTS_R
# The root joint carries the translation only; its rotation stays at rest (the pelvis turns the body).
ROOT_JOINT = "Root"

GROUPS: dict[str, tuple[str, ...]] = {"arms": ARM_JOINTS, "body": BODY_JOINTS, "fingers": FINGER_JOINTS}


def indices(names: tuple[str, ...]) -> list[int]:
    return [JOINT_INDEX[n] for n in names]


ARM_IDX = indices(ARM_JOINTS)
BODY_IDX = indices(BODY_JOINTS)
FINGER_IDX = indices(FINGER_JOINTS)
HAND_JOINT = {"left": "hand_l", "right": "hand_r"}
SIDES = ("left", "right")
SIDE_SUFFIX = {"left": "l", "right": "r"}  # joint-name suffix of each side


# Largest rotation from rest (degrees) per joint kind: the IK clamps to these and the dataset
# check counts anything beyond as a violation.
JOINT_LIMITS_DEG = {
    "pelvis": 60, "spine": 40, "neck_01": 50, "head": 50, "clavicle": 35, "upperarm": 160,
    "lowerarm": 160, "hand": 100, "thigh": 100, "calf": 130, "foot": 45, "ball": 40,
    "thumb": 110, "index": 110, "middle": 110, "ring": 110, "pinky": 110, "Root": 0.5,
}


def joint_limit_deg(name: str) -> float:
    key = name.split("_")[0] if not name.startswith(("neck", "Root")) else name
    return JOINT_LIMITS_DEG.get(key, JOINT_LIMITS_DEG.get(name, 180))
