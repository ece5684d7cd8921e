"""A library of named postures, like a body-scanning protocol, as joint angles of the 17-bone skeleton.

A posture is a small set of anatomical degrees of freedom (degrees), in the template's rest frame
(+y up, +z front, +x the subject's left):

* trunk and head, ``lower_back``, ``upper_back``, ``head``: ``(flex, lat, twist)`` relative to the
  parent: ``flex`` bends forward (rotation about +x), ``lat`` bends towards the subject's left,
  ``twist`` turns the front towards the subject's left;
* per side ``l_`` / ``r_`` (every side written in its own mirror frame, so the same numbers mean
  the same movement on both sides):

  - ``clav = (elevation, protraction)``: shoulder shrug up, shoulder forward;
  - ``arm = (upper, fore)`` and ``leg = (thigh, shin)``: the directions of the two limb segments
    in the trunk (arm) or pelvis (leg) frame, each as ``(e, p)``: ``e`` the angle from straight
    down (0 hanging, 90 horizontal, 180 straight up) and ``p`` the azimuth of the horizontal part,
    0 lateral (away from the body), 90 forward, 180 medial (across the body), -90 backward;
  - ``ankle``: plantar flexion (toes down) relative to the shin;
  - ``rot = (humeral, femoral)``: extra rotation of the upper arm / thigh about its own axis.

Limbs are posed like two-link chains: the upper segment turns from its rest direction to the
requested one, twisted about its own axis so that the elbow (knee) hinge bends the lower segment
onto the requested direction; the elbow angle is the angle between the two directions. Limits:
elbow and knee angles in [0, 150] degrees, the humerus twist within +-150 degrees and the femur
twist within +-45 degrees of the untwisted swing, trunk and head angles within
:data:`ANGLE_LIMITS`. Random perturbation adds Gaussian noise to every degree of freedom and
then applies the limits.

Rotations are returned as local rotation matrices (each bone relative to its parent, about its
head joint, in rest axes): exactly the quaternions of ``fitting.skeleton``'s 72 parameters.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from data_schema import skeleton as sk

B = {n: i for i, n in enumerate(sk.BONE_NAMES)}
MIRROR = np.diag([-1.0, 1.0, 1.0])

#: (min, max) degrees for trunk and head angles (flex, lat, twist).
ANGLE_LIMITS = {
    "lower_back": ((-25.0, 70.0), (-30.0, 30.0), (-30.0, 30.0)),
    "upper_back": ((-20.0, 50.0), (-30.0, 30.0), (-40.0, 40.0)),
    "head": ((-50.0, 60.0), (-35.0, 35.0), (-70.0, 70.0)),
}
CLAV_LIMITS = ((-10.0, 30.0), (-20.0, 25.0))
ANKLE_LIMITS = (-30.0, 50.0)
HINGE_LIMITS = (0.0, 150.0)
TWIST_LIMITS = {"arm": 150.0, "leg": 45.0}

#: Standard deviations (degrees) of the random perturbation of each kind of degree of freedom.
PERTURB_SD = {"trunk": 4.0, "head": 7.0, "clav": 3.0, "limb_e": 7.0, "limb_p": 10.0, "ankle": 5.0,
              "arm_rot": 8.0, "leg_rot": 4.0}


@dataclass(frozen=True)
class Posture:
    """A named posture: trunk/head angles and per-side limb directions (see the module docstring)."""

    name: str
    description: str
    lower_back: tuple = (0.0, 0.0, 0.0)
    upper_back: tuple = (0.0, 0.0, 0.0)
    head: tuple = (0.0, 0.0, 0.0)
    l_clav: tuple = (0.0, 0.0)
    r_clav: tuple = (0.0, 0.0)
    l_arm: tuple = ((10.0, 0.0), (15.0, 40.0))
    r_arm: tuple = ((10.0, 0.0), (15.0, 40.0))
    l_leg: tuple = ((3.0, 0.0), (3.0, 0.0))
    r_leg: tuple = ((3.0, 0.0), (3.0, 0.0))
    l_ankle: float = 0.0
    r_ankle: float = 0.0
    symmetric: bool = field(default=True)
    l_rot: tuple = (0.0, 0.0)
    r_rot: tuple = (0.0, 0.0)

    def mirrored(self) -> Posture:
        """The left/right mirror image (sides swapped, lateral bends and twists negated)."""
        def neg(a):
            return (a[0], -a[1], -a[2])
        return Posture(self.name, self.description, neg(self.lower_back), neg(self.upper_back), neg(self.head),
                       self.r_clav, self.l_clav, self.r_arm, self.l_arm, self.r_leg, self.l_leg,
                       self.r_ankle, self.l_ankle, self.symmetric, self.r_rot, self.l_rot)


def _both(**kw):
    """Keyword arguments with ``arm``/``leg``/``clav``/``ankle`` given once for both sides."""
    out = {}
    for k, v in kw.items():
        if k in ("arm", "leg", "clav", "ankle"):
            out["l_" + k] = v
            out["r_" + k] = v
        else:
            out[k] = v
    return out


def _p(name, description, **kw) -> Posture:
    kw = _both(**kw)
    sym = all(kw.get("l_" + k, None) == kw.get("r_" + k, None) for k in ("arm", "leg", "clav", "ankle"))
    sym = sym and all(abs(kw.get(t, (0, 0, 0))[1]) < 1e-9 and abs(kw.get(t, (0, 0, 0))[2]) < 1e-9
                      for t in ("lower_back", "upper_back", "head"))
    return Posture(name, description, symmetric=sym, **kw)


A_ARM = ((42.0, 0.0), (48.0, 15.0))
DOWN_ARM = ((8.0, 5.0), (12.0, 40.0))
STAND = ((3.0, 0.0), (3.0, 0.0))

#: The posture library (name -> :class:`Posture`).
POSTURES: dict[str, Posture] = {p.name: p for p in [
    _p("a_pose", "arms out and down at about 45 degrees", arm=A_ARM, leg=((5.0, 0.0), (5.0, 0.0))),
    _p("t_pose", "arms straight out to the sides", arm=((90.0, 0.0), (90.0, 5.0)), leg=((5.0, 0.0), (5.0, 0.0))),
    _p("scan_pose", "scanner stance: arms slightly out, feet apart", arm=((28.0, 0.0), (30.0, 10.0)),
       leg=((9.0, 0.0), (9.0, 0.0))),
    _p("arms_down", "relaxed standing, arms at the sides", arm=DOWN_ARM, leg=STAND),
    _p("attention", "standing straight, arms tight at the sides, feet together", arm=((4.0, 0.0), (5.0, 30.0)),
       leg=((1.0, 0.0), (1.0, 0.0))),
    _p("wide_stance", "feet wide apart, arms out", arm=((55.0, 0.0), (58.0, 10.0)), leg=((16.0, 0.0), (16.0, 0.0))),
    _p("arms_up", "both arms straight up", arm=((168.0, 0.0), (172.0, 0.0)), leg=STAND),
    _p("arms_up_v", "arms up in a V", arm=((140.0, 0.0), (145.0, 0.0)), leg=((6.0, 0.0), (6.0, 0.0))),
    _p("arms_forward", "both arms straight forward", arm=((88.0, 85.0), (90.0, 88.0)), leg=STAND),
    _p("arms_crossed", "forearms crossed over the chest", leg=STAND,
       l_arm=((38.0, 75.0), (105.0, 160.0)), r_arm=((28.0, 65.0), (84.0, 165.0))),
    _p("hands_on_hips", "hands on the hips, elbows out", arm=((55.0, -35.0), (55.0, 175.0)),
       leg=((5.0, 0.0), (5.0, 0.0))),
    _p("hands_on_head", "hands on top of the head, elbows out", arm=((120.0, 15.0), (130.0, 180.0)), leg=STAND),
    _p("hands_behind_head", "hands behind the head, elbows back", arm=((115.0, -10.0), (110.0, -175.0)), leg=STAND),
    _p("hands_clasped_front", "hands together in front of the belly", arm=((22.0, 55.0), (75.0, 122.0)), leg=STAND),
    _p("boxing_guard", "fists up in front of the chin", arm=((30.0, 55.0), (150.0, 120.0)),
       leg=((8.0, 0.0), (8.0, 0.0)), lower_back=(5.0, 0.0, 0.0)),
    _p("shrug", "shoulders pulled up, arms down", clav=(22.0, 5.0), arm=DOWN_ARM, leg=STAND),
    _p("look_up", "head tilted back, arms out", head=(-35.0, 0.0, 0.0), arm=A_ARM, leg=STAND),
    _p("look_down", "head bowed, arms down", head=(40.0, 0.0, 0.0), arm=DOWN_ARM, leg=STAND),
    _p("bend_forward", "bending forward from the waist, arms hanging", lower_back=(45.0, 0.0, 0.0),
       upper_back=(25.0, 0.0, 0.0), head=(5.0, 0.0, 0.0), arm=((68.0, 88.0), (72.0, 92.0)), leg=STAND),
    _p("bend_forward_deep", "deep forward bend, hands towards the shins, knees soft",
       lower_back=(65.0, 0.0, 0.0), upper_back=(35.0, 0.0, 0.0), head=(10.0, 0.0, 0.0),
       arm=((95.0, 88.0), (100.0, 92.0)), leg=((12.0, 90.0), (8.0, -90.0))),
    _p("bow", "a slight bow, arms at the sides", lower_back=(25.0, 0.0, 0.0), upper_back=(10.0, 0.0, 0.0),
       head=(15.0, 0.0, 0.0), arm=((30.0, 80.0), (33.0, 85.0)), leg=STAND),
    _p("lean_back", "leaning back, hands on the lower back", lower_back=(-15.0, 0.0, 0.0), upper_back=(-12.0, 0.0, 0.0),
       head=(-10.0, 0.0, 0.0), arm=((45.0, -60.0), (40.0, -150.0)), leg=STAND),
    _p("bend_sideways", "bending to the left, right arm over the head", lower_back=(0.0, 14.0, 0.0),
       upper_back=(0.0, 20.0, 0.0), head=(0.0, 8.0, 0.0), l_arm=((22.0, 0.0), (22.0, 15.0)),
       r_arm=((150.0, 5.0), (160.0, 120.0)), leg=((6.0, 0.0), (6.0, 0.0))),
    _p("twist", "upper body turned to the left, arms out", lower_back=(0.0, 0.0, 12.0), upper_back=(0.0, 0.0, 25.0),
       head=(0.0, 0.0, 20.0), arm=((60.0, 20.0), (62.0, 30.0)), leg=((6.0, 0.0), (6.0, 0.0))),
    _p("twist_bend", "bending forward and turning to the left", lower_back=(30.0, 0.0, 12.0),
       upper_back=(15.0, 0.0, 20.0), head=(0.0, 0.0, 10.0), arm=((60.0, 80.0), (65.0, 90.0)), leg=STAND),
    _p("squat", "full squat, arms forward", lower_back=(25.0, 0.0, 0.0), upper_back=(10.0, 0.0, 0.0),
       head=(-20.0, 0.0, 0.0), arm=((85.0, 80.0), (88.0, 85.0)), leg=((92.0, 75.0), (28.0, -90.0)), ankle=-15.0),
    _p("half_squat", "knees bent, arms forward", lower_back=(25.0, 0.0, 0.0), upper_back=(5.0, 0.0, 0.0),
       head=(-10.0, 0.0, 0.0), arm=((80.0, 85.0), (82.0, 88.0)), leg=((55.0, 82.0), (12.0, -90.0)), ankle=-10.0),
    _p("kneeling", "kneeling upright on both knees", arm=DOWN_ARM, leg=((4.0, 0.0), (88.0, -88.0)), ankle=35.0),
    _p("kneeling_sitting", "kneeling, sitting back on the heels, hands on the thighs",
       lower_back=(5.0, 0.0, 0.0), arm=((22.0, 70.0), (75.0, 100.0)),
       leg=((70.0, 85.0), (85.0, -92.0)), ankle=35.0),
    _p("kneel_one_knee", "on the right knee, left foot forward", l_leg=((88.0, 88.0), (3.0, 0.0)),
       r_leg=((8.0, -90.0), (88.0, -90.0)), r_ankle=30.0, arm=DOWN_ARM),
    _p("sitting", "sitting on an invisible stool, hands on the thighs", arm=((20.0, 60.0), (78.0, 95.0)),
       leg=((88.0, 82.0), (3.0, 0.0))),
    _p("sitting_leaning", "sitting, leaning forward, elbows on the knees", lower_back=(30.0, 0.0, 0.0),
       upper_back=(10.0, 0.0, 0.0), arm=((62.0, 75.0), (95.0, 120.0)), leg=((85.0, 78.0), (5.0, 0.0))),
    _p("one_leg_raised", "standing on the right leg, left knee raised to the hip", l_leg=((88.0, 88.0), (5.0, 0.0)),
       r_leg=STAND, arm=((35.0, 0.0), (40.0, 15.0))),
    _p("leg_side", "left leg lifted to the side", l_leg=((40.0, 0.0), (41.0, 0.0)), r_leg=((4.0, 0.0), (4.0, 0.0)),
       lower_back=(0.0, -6.0, 0.0), arm=((70.0, 0.0), (72.0, 10.0))),
    _p("leg_back", "left leg stretched back, leaning forward", l_leg=((35.0, -88.0), (40.0, -90.0)),
       r_leg=STAND, lower_back=(15.0, 0.0, 0.0), arm=((60.0, 30.0), (62.0, 40.0)), l_ankle=20.0),
    _p("lunge", "long step forward, left knee bent", lower_back=(5.0, 0.0, 0.0), l_leg=((75.0, 88.0), (5.0, -90.0)),
       r_leg=((40.0, -88.0), (45.0, -90.0)), r_ankle=-15.0, arm=((55.0, -35.0), (55.0, 175.0))),
    _p("walk_step", "walking: left foot forward, right arm forward",
       l_leg=((22.0, 88.0), (8.0, 80.0)), r_leg=((15.0, -88.0), (35.0, -90.0)),
       l_arm=((18.0, -80.0), (22.0, -40.0)), r_arm=((20.0, 80.0), (40.0, 95.0)), r_ankle=20.0),
    _p("walk_passing", "walking: right leg swinging through, knee bent",
       l_leg=((4.0, 0.0), (4.0, 0.0)), r_leg=((22.0, 88.0), (45.0, -90.0)), r_ankle=15.0,
       l_arm=((10.0, 80.0), (25.0, 95.0)), r_arm=((10.0, -80.0), (14.0, -20.0))),
    _p("run_step", "running: left knee up, right leg pushing back, elbows bent", lower_back=(10.0, 0.0, 0.0),
       l_leg=((60.0, 88.0), (25.0, -90.0)), r_leg=((25.0, -88.0), (75.0, -90.0)), r_ankle=30.0,
       l_arm=((35.0, -80.0), (80.0, 60.0)), r_arm=((40.0, 80.0), (120.0, 110.0))),
    _p("reach_up", "left arm reaching straight up", l_arm=((170.0, 5.0), (173.0, 5.0)), r_arm=DOWN_ARM,
       upper_back=(0.0, -5.0, 0.0), leg=STAND),
    _p("reach_forward", "leaning forward, left arm reaching ahead", lower_back=(15.0, 0.0, 0.0),
       upper_back=(10.0, 0.0, 5.0), l_arm=((100.0, 88.0), (102.0, 90.0)), r_arm=((20.0, 40.0), (30.0, 60.0)),
       leg=STAND),
    _p("reach_side", "left arm reaching out, leaning left", upper_back=(0.0, 12.0, 0.0),
       l_arm=((95.0, 0.0), (96.0, 5.0)), r_arm=((30.0, 0.0), (35.0, 20.0)), leg=((7.0, 0.0), (7.0, 0.0))),
    _p("reach_down", "bending with soft knees, left hand reaching to the floor", lower_back=(50.0, 0.0, 5.0),
       upper_back=(25.0, 0.0, 0.0), l_arm=((100.0, 85.0), (100.0, 88.0)), r_arm=((50.0, 40.0), (70.0, 70.0)),
       leg=((25.0, 85.0), (10.0, -90.0))),
    _p("wave", "left hand raised, waving", l_arm=((85.0, 5.0), (175.0, 30.0)), r_arm=DOWN_ARM, leg=STAND),
    _p("phone_call", "left hand at the ear", l_arm=((35.0, 50.0), (160.0, 150.0)), r_arm=DOWN_ARM, leg=STAND,
       head=(0.0, 8.0, 0.0)),
    _p("contrapposto", "weight on the right leg, left knee relaxed", lower_back=(0.0, 4.0, 0.0),
       l_leg=((8.0, 60.0), (12.0, -40.0)), r_leg=((4.0, 0.0), (4.0, 0.0)), arm=DOWN_ARM),
    _p("tiptoe_stretch", "on tiptoes, arms up", arm=((160.0, 5.0), (165.0, 5.0)), leg=STAND, ankle=30.0),
]}


def posture_names() -> list[str]:
    """The names of the library's postures, in library order."""
    return list(POSTURES)


# ---------------------------------------------------------------------------------------------
# rotations

def _rot(axis: np.ndarray, angle_deg: float) -> np.ndarray:
    """Rotation matrix about a (unit) axis (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    t = np.radians(angle_deg)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _rot_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    from fitting.skeleton import rotation_between
    return rotation_between(a, b)


def _euler(flex: float, lat: float, twist: float) -> np.ndarray:
    """Trunk/head rotation: flex about +x (forward), lat about -z (towards +x), twist about +y."""
    return _rot([0, 1.0, 0], twist) @ _rot([1.0, 0, 0], flex) @ _rot([0, 0, -1.0], lat)


def direction(e: float, p: float) -> np.ndarray:
    """Unit direction of a left-side limb segment: ``e`` degrees from straight down, azimuth ``p``."""
    e, p = np.radians(e), np.radians(p)
    horiz = np.array([np.cos(p), 0.0, np.sin(p)])
    return np.cos(e) * np.array([0.0, -1.0, 0.0]) + np.sin(e) * horiz


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(np.dot(np.cross(a, b), axis), np.dot(a, b))))


@dataclass(frozen=True)
class LimbRest:
    """Rest geometry of a two-segment limb of the left side: directions, hinge, rest hinge angle."""

    upper: np.ndarray
    lower: np.ndarray
    hinge: np.ndarray
    angle0: float


def limb_rest(joints: np.ndarray, kind: str) -> LimbRest:
    """Rest geometry of the left arm (``kind="arm"``) or leg (``"leg"``) from rest joints (18, 3)."""
    J = sk.JOINT_INDEX
    a, b, c = (("l_shoulder", "l_elbow", "l_hand") if kind == "arm" else ("l_hip", "l_knee", "l_ankle"))
    u = joints[J[b]] - joints[J[a]]
    f = joints[J[c]] - joints[J[b]]
    u, f = u / np.linalg.norm(u), f / np.linalg.norm(f)
    if kind == "arm":
        h = np.cross(u, f)             # the rest elbow is bent forward: its hinge is well defined
    else:
        x = np.array([1.0, 0.0, 0.0])  # the knee hinge is the lateral axis (the rest knee is almost straight)
        h = x - np.dot(x, u) * u
    h = h / np.linalg.norm(h)
    return LimbRest(u, f, h, _signed_angle(u, f, h))


def _smoothstep(x: float, a: float, b: float) -> float:
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return float(t * t * (3 - 2 * t))


#: Hinge angles (degrees) over which the twist implied by the lower segment fades in: a nearly
#: straight limb's hinge axis is ill-defined (noise would spin the limb about its axis).
TWIST_FADE = {"arm": (15.0, 35.0), "leg": (20.0, 45.0)}


def limb_rotations(rest: LimbRest, upper_dir: np.ndarray, lower_dir: np.ndarray, kind: str,
                   extra_twist: float = 0.0) -> tuple[np.ndarray, np.ndarray, dict]:
    """Local rotations (upper segment relative to its parent, lower relative to upper) of a left limb.

    The twist about the upper segment that puts the hinge where the lower direction asks fades in
    with the hinge angle (:data:`TWIST_FADE`); ``extra_twist`` (humeral / femoral rotation,
    degrees) is added. Returns the two rotations and the joint values (hinge angle, twist), after
    limits.
    """
    u = upper_dir / np.linalg.norm(upper_dir)
    f = lower_dir / np.linalg.norm(lower_dir)
    R_min = _rot_between(rest.upper, u)
    h_def = R_min @ rest.hinge
    ang = float(np.degrees(np.arccos(np.clip(np.dot(u, f), -1.0, 1.0))))
    c = np.cross(u, f)
    twist = 0.0
    if np.linalg.norm(c) > 1e-6:
        twist = _signed_angle(h_def, c / np.linalg.norm(c), u) * _smoothstep(ang, *TWIST_FADE[kind])
    twist += extra_twist
    lim = TWIST_LIMITS[kind]
    twist = float(np.clip(twist, -lim, lim))
    ang = float(np.clip(ang, *HINGE_LIMITS))
    R_upper = _rot(u, twist) @ R_min
    R_lower = _rot(rest.hinge, ang - rest.angle0)
    return R_upper, R_lower, {"hinge": ang, "twist": twist}


def perturb(posture: Posture, rng: np.random.Generator, scale: float = 1.0) -> Posture:
    """The posture with Gaussian noise (:data:`PERTURB_SD` times ``scale``) on every degree of freedom."""
    sd = {k: v * scale for k, v in PERTURB_SD.items()}

    def trunk(a, s):
        return tuple(float(x) for x in np.asarray(a) + rng.normal(0.0, s, 3))

    def limb(segs):
        return tuple((float(e + rng.normal(0.0, sd["limb_e"])), float(p + rng.normal(0.0, sd["limb_p"])))
                     for e, p in segs)

    return Posture(
        posture.name, posture.description,
        trunk(posture.lower_back, sd["trunk"]), trunk(posture.upper_back, sd["trunk"]), trunk(posture.head, sd["head"]),
        tuple(float(x) for x in np.asarray(posture.l_clav) + rng.normal(0.0, sd["clav"], 2)),
        tuple(float(x) for x in np.asarray(posture.r_clav) + rng.normal(0.0, sd["clav"], 2)),
        limb(posture.l_arm), limb(posture.r_arm), limb(posture.l_leg), limb(posture.r_leg),
        float(posture.l_ankle + rng.normal(0.0, sd["ankle"])), float(posture.r_ankle + rng.normal(0.0, sd["ankle"])),
        posture.symmetric,
        tuple(float(x) for x in np.asarray(posture.l_rot) + rng.normal(0.0, [sd["arm_rot"], sd["leg_rot"]])),
        tuple(float(x) for x in np.asarray(posture.r_rot) + rng.normal(0.0, [sd["arm_rot"], sd["leg_rot"]])),
    )


def blend(a: Posture, b: Posture, t: float) -> Posture:
    """``(1 - t) a + t b`` on every angle (used to repair a posture towards a safe one)."""
    def mix(x, y):
        return tuple(mix(xx, yy) for xx, yy in zip(x, y)) if isinstance(x, tuple) else (1 - t) * x + t * y
    f1 = ("lower_back", "upper_back", "head", "l_clav", "r_clav", "l_arm", "r_arm", "l_leg", "r_leg",
          "l_ankle", "r_ankle")
    return Posture(a.name, a.description, *(mix(getattr(a, f), getattr(b, f)) for f in f1), a.symmetric,
                   mix(a.l_rot, b.l_rot), mix(a.r_rot, b.r_rot))


def local_rotations(posture: Posture, joints: np.ndarray) -> tuple[np.ndarray, dict]:
    """(17, 3, 3) local bone rotations (relative to the parent bone, rest axes) of a posture.

    ``joints`` are the body's rest joints (18, 3) (the limb rest directions come from them).
    The second value records the joint values actually used (after limits).
    """
    R = np.tile(np.eye(3), (sk.N_BONES, 1, 1))
    used: dict = {}
    for bone in ("lower_back", "upper_back", "head"):
        ang = [float(np.clip(a, *lim)) for a, lim in zip(getattr(posture, bone), ANGLE_LIMITS[bone])]
        used[bone] = ang
        R[B[bone]] = _euler(*ang)
    # the hips hang off the root bone: undo the lower-back bend so the pelvis and legs stay put
    for side in "lr":
        R[B[f"{side}_hip"]] = R[B["lower_back"]].T
    mirrored_joints = joints * np.array([-1.0, 1.0, 1.0])
    mirrored_joints = mirrored_joints[sk.mirror_joint_permutation()]
    for side in "lr":
        # every side is computed in the left-side frame; the right side uses the mirrored rest joints
        J = joints if side == "l" else mirrored_joints
        M = np.eye(3) if side == "l" else MIRROR
        for kind, (b_up, b_lo) in (("arm", ("upper_arm", "forearm")), ("leg", ("thigh", "shin"))):
            rest = limb_rest(J, kind)
            (e1, p1), (e2, p2) = getattr(posture, f"{side}_{kind}")
            e1, e2 = float(np.clip(e1, 0.0, 180.0)), float(np.clip(e2, 0.0, 180.0))
            extra = getattr(posture, f"{side}_rot")[0 if kind == "arm" else 1]
            R_up, R_lo, vals = limb_rotations(rest, direction(e1, p1), direction(e2, p2), kind, extra)
            R[B[f"{side}_{b_up}"]] = M @ R_up @ M
            R[B[f"{side}_{b_lo}"]] = M @ R_lo @ M
            used[f"{side}_{kind}"] = {"upper": [e1, p1], "lower": [e2, p2], **vals}
            if kind == "leg":
                ankle = float(np.clip(getattr(posture, f"{side}_ankle"), *ANKLE_LIMITS))
                R[B[f"{side}_foot"]] = M @ _rot(rest.hinge, ankle) @ M
                used[f"{side}_ankle"] = ankle
        elev, prot = (float(np.clip(a, *lim)) for a, lim in zip(getattr(posture, f"{side}_clav"), CLAV_LIMITS))
        R[B[f"{side}_clavicle"]] = M @ (_rot([0, 0, 1.0], elev) @ _rot([0, 1.0, 0], -prot)) @ M
        used[f"{side}_clav"] = [elev, prot]
    return R, used


def pose_params(R_local: np.ndarray, root_rotation: np.ndarray | None = None,
                translation: np.ndarray | None = None) -> np.ndarray:
    """The 72 ``fitting.skeleton`` parameters of local bone rotations (plus a global root rotation)."""
    from fitting.skeleton import identity_params, matrix_to_quat, quat_slice

    x = identity_params()
    for b in range(sk.N_BONES):
        Rb = R_local[b] if b or root_rotation is None else root_rotation @ R_local[0]
        x[quat_slice(b)] = matrix_to_quat(Rb)
    if translation is not None:
        x[5:8] = translation
    return x
