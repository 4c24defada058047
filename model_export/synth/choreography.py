"""Intent choreography: the beats of each action, relative to body landmarks (docs/ARCHITECTURE.md, "Choreography").

A take is a list of `Beat`s: at time fraction `at` of the take, the object's use point is at an
anchor (a body landmark or a point derived from the grasp) plus an offset in the body's frame
(x left, y up, z forward), with the object turned by `tilt` (axis in the body frame, degrees)
from its grasp orientation, optionally turned so its use point faces the body. Between beats
the object moves on minimum-jerk profiles. `Wiggle`s add oscillations (strokes, shakes, twists)
on a window of the take. Ranges are sampled per take and scaled by the subject's style.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from service.vocabulary import ASSISTED_PAIRS, grasps_with_both_hands

# Strokes, shakes and twists stay below half the keyframe rate (8 fps: 4 Hz) with margin, so the
# 15 keyframes the model learns from sample each cycle at least four times instead of aliasing it.
MAX_STROKE_HZ = 2.0


@dataclass
class Beat:
    at: float  # time fraction of the take, 0..1
    anchor: str  # "grasp" | "mouth" | "eyes" | "ear" | "chest" | "front" | "meet" | "overhead" | "aside" | "wrist_other"
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # metres, body frame (x left, y up, z forward)
    tilt: tuple[tuple[float, float, float], float] | None = None  # (axis in body frame, degrees)
    face: bool = False  # turn the object so its use point faces the body
    across: bool = False  # turn the object so its use point points sideways (a flute across the face)
    head_pitch: float = 0.0  # degrees, + looks up / tilts back
    look: str = "object"  # where the head looks: "object" | "forward" | "receiver"
    # Turn the object (least turn from its grasp orientation) so that the holding wrist lies in
    # this body-frame direction from the use point: a phone at the ear with the wrist below and
    # ahead of it, not folded back onto the shoulder where the arm cannot follow smoothly.
    wrist_dir: tuple[float, float, float] | None = None
    part: int = 0  # a chained take's part (0: the lead intent, 1: the main one); `at` is within it


@dataclass
class Wiggle:
    start: float
    end: float
    kind: str  # "translate" | "rotate"
    axis: tuple[float, float, float]  # body frame
    amplitude: float  # metres or degrees
    hz: float
    part: int = 0  # a chained take's part; start and end are within it


@dataclass
class Take:
    beats: list[Beat]
    wiggles: list[Wiggle] = field(default_factory=list)
    hands: tuple[str, ...] = ("right",)  # hands on the object at the grasp
    switch: tuple[float, float] | None = None  # offhand: (both hands from, giver releases at)
    assisting: bool = False  # the free hand works on the object (choreography only)
    trunk_lean: float = 0.0  # extra forward lean at the peak, degrees
    lean_from: float = 0.2  # when that lean starts, in take durations from the grasp
    parts: int = 1  # 2 for a chained take: the lead intent, then the main one (`chain_takes`)


# Chained takes (`imos data synth --chained-fraction F`): a take of the main intent that starts where a
# lead intent left the body. Leads end somewhere a next intent can start from: not pass (held out at
# arm's length by a leaning trunk) nor offhand (in the other hand).
NOT_LEADS = frozenset({"pass", "offhand"})


def chain_takes(lead: Take, main: Take) -> Take:
    """The lead take, then the main take from where the lead left the object (part 1, one take
    duration later); the main intent's grasp beat is dropped and its beats anchored at the grasp
    are anchored where the lead left the object (model_export/synth/sequence.py). The hands must
    agree: the main take's grasp hands are the lead's."""
    grasp_hands = main.hands if main.switch is None else main.hands[:1]
    if tuple(grasp_hands) != tuple(lead.hands) or lead.switch is not None:
        raise ValueError(f"a chain holds the object in {lead.hands} from the lead; the main take grasps with "
                         f"{grasp_hands}")
    switch = None if main.switch is None else (1 + main.switch[0], 1 + main.switch[1])
    return Take(beats=[*lead.beats, *(replace(b, part=1) for b in main.beats[1:])],
                wiggles=[*lead.wiggles, *(replace(w, part=1) for w in main.wiggles)], hands=main.hands,
                switch=switch, assisting=main.assisting, trunk_lean=main.trunk_lean,
                lean_from=1 + main.lean_from, parts=2)


def lead_intents(intent: str, obj: str, two_handed_object: bool, pairs, excluded=frozenset()) -> list[str]:
    """The intents a chained take of (intent, obj) may start from: pairs of the object (not in
    `excluded`), not NOT_LEADS, holding it with the hands the main intent grasps with."""
    main_two = intent != "offhand" and grasps_with_both_hands(intent, obj, two_handed_object)
    return [i for i, o in pairs if o == obj and i not in NOT_LEADS and (i, o) not in excluded
            and grasps_with_both_hands(i, obj, two_handed_object) == main_two]


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def make_take(intent: str, obj: str, rng: np.random.Generator, amp: float, hand: str,
              two_handed_object: bool, tempo: float = 1.0) -> Take:
    """One take of (intent, object): beats sampled within the choreography's ranges; `tempo`
    scales the oscillations' rates (at most MAX_STROKE_HZ)."""
    t = _beats(intent, obj, rng, amp, hand, two_handed_object)
    for w in t.wiggles:
        w.hz = min(MAX_STROKE_HZ, w.hz * tempo)
    return t


def _beats(intent: str, obj: str, rng: np.random.Generator, amp: float, hand: str,
           two_handed_object: bool) -> Take:
    side = 1.0 if hand == "left" else -1.0  # +x is the body's left
    two = grasps_with_both_hands(intent, obj, two_handed_object)
    hands: tuple[str, ...] = ("left", "right") if two else (hand,)
    beats = [Beat(0.0, "grasp")]
    wig: list[Wiggle] = []
    t = Take(beats=beats, wiggles=wig, hands=hands, assisting=(intent, obj) in ASSISTED_PAIRS)
    a = amp

    if intent == "lift":
        rise = _u(rng, 0.15, 0.35) * a
        beats += [Beat(_u(rng, 0.35, 0.45), "grasp", (0, rise, 0)), Beat(0.7, "grasp", (0, rise, 0)),
                  Beat(1.0, "grasp", (0, rise * 0.3, 0))]
    elif intent == "inspect":
        # Turn it back and forth (1-2 turns of 45-180 degrees in all), mostly with the forearm.
        axis = (0.0, 1.0, 0.0) if rng.random() < 0.6 else (0.0, 0.0, 1.0)
        dist = _u(rng, 0.3, 0.4)
        beats += [Beat(0.4, "eyes", (0, -0.08, dist), look="object"),
                  Beat(1.0, "eyes", (0, -0.12, dist))]
        turn = _u(rng, 25, 45) * a * (0.5 if two else 1.0)  # two hands turn a big object less
        wig.append(Wiggle(0.4, 1.0, "rotate", axis, turn, _u(rng, 0.8, 1.4)))
    elif intent == "pass":
        reach = _u(rng, 0.62, 0.72)  # the object held out at arm's length before the sternum
        beats += [Beat(_u(rng, 0.45, 0.55), "chest", (side * 0.08, -0.05, reach), look="receiver"),
                  Beat(1.0, "chest", (side * 0.08, -0.05, reach), look="receiver")]
        t.trunk_lean = _u(rng, 10, 18)
    elif intent == "offhand":
        other = "right" if hand == "left" else "left"
        t.hands = (hand,)
        beats += [Beat(0.4, "meet", (0, 0, _u(rng, 0.25, 0.35))), Beat(0.6, "meet", (0, 0, 0.3)),
                  Beat(1.0, "aside", (-side * _u(rng, 0.15, 0.25), 0.1, 0.1))]
        t.switch = (0.45, 0.6)
        t.hands = (hand, other)  # giver first
    elif intent in ("drink", "toast"):
        tilt = _u(rng, 30, 70) * a if obj != "waterbottle" else _u(rng, 60, 95) * a
        back = _u(rng, 10, 25)
        if intent == "toast":
            beats += [Beat(0.35, "eyes", (side * 0.05, -0.05, 0.35)), Beat(0.5, "eyes", (side * 0.05, -0.03, 0.42)),
                      Beat(0.65, "eyes", (side * 0.05, -0.05, 0.35)), Beat(1.0, "mouth", (0, 0, 0.05), tilt=((1, 0, 0), -tilt * 0.7), face=True, head_pitch=back * 0.7, look="forward")]
        else:
            beats += [Beat(0.35, "mouth", (0, -0.01, 0.04), tilt=((1, 0, 0), -tilt * 0.3), face=True, look="forward"),
                      Beat(0.55, "mouth", (0, 0.0, 0.02), tilt=((1, 0, 0), -tilt), face=True, head_pitch=back, look="forward"),
                      Beat(0.75, "mouth", (0, -0.01, 0.03), tilt=((1, 0, 0), -tilt * 0.9), face=True, head_pitch=back * 0.8, look="forward"),
                      Beat(1.0, "chest", (side * 0.05, -0.1, 0.3), tilt=((1, 0, 0), -tilt * 0.1), face=True)]
    elif intent == "pour":
        tilt = _u(rng, 40, 80) * a
        over = (-side * _u(rng, 0.2, 0.3), 0.15, 0.0)  # above a point on the table, toward the midline
        beats += [Beat(0.35, "aside", over), Beat(0.6, "aside", over, tilt=((0, 0, 1), side * tilt)),
                  Beat(0.85, "aside", over, tilt=((0, 0, 1), side * tilt)), Beat(1.0, "aside", over)]
    elif intent in ("eat", "brush"):
        beats += [Beat(0.35, "mouth", (0, 0, 0.03), face=True, look="forward"),
                  Beat(0.75, "mouth", (0, 0, 0.03), face=True, look="forward"),
                  Beat(1.0, "chest", (side * 0.03, 0.0, 0.3), face=True)]
        if intent == "brush":
            wig.append(Wiggle(0.38, 0.75, "translate", (1, 0, 0), _u(rng, 0.02, 0.035), _u(rng, 1.4, 1.9)))
        else:
            wig.append(Wiggle(0.38, 0.7, "translate", (0, 0, 1), 0.015, 1.5))
    elif intent in ("peel", "squeeze", "clean", "open", "set", "browse"):
        beats += [Beat(0.4, "chest", (side * 0.02, -0.02, 0.3), face=intent == "browse"),
                  Beat(1.0, "chest", (side * 0.02, -0.04, 0.3), face=intent == "browse")]
        wig.append(Wiggle(0.45, 0.95, "rotate", (0, 1, 0) if intent == "open" else (1, 0, 0), 8.0, 1.5))
    elif intent in ("see", "takepicture"):
        far = 0.05 if obj in ("binoculars", "camera") else _u(rng, 0.09, 0.12)  # reading the clock face
        beats += [Beat(0.4, "eyes", (0, 0, far), face=True, look="forward"),
                  Beat(0.8, "eyes", (0, 0, far), face=True, look="forward"),
                  Beat(1.0, "eyes", (0, -0.15, far + 0.1), face=True)]
    elif intent == "call":
        ear = 1.0 if hand == "left" else -1.0
        # The wrist below and ahead of the ear, toward the jaw, the forearm nearly upright. The
        # phone's grip is not mirror-symmetric, so each hand has the direction that turns it least
        # on the way up (measured: the smoothest arm over the generated calls).
        below = (-ear * 0.2, -0.6, 0.8) if hand == "left" else (-ear * 0.3, -0.9, 0.3)
        beats += [Beat(0.4, "ear", (ear * 0.03, -0.03, 0.0), wrist_dir=below, look="forward"),
                  Beat(0.85, "ear", (ear * 0.03, -0.03, 0.0), wrist_dir=below, look="forward"),
                  Beat(1.0, "ear", (ear * 0.05, -0.08, 0.05), wrist_dir=below)]
    elif intent == "wear":
        if obj == "watch":
            beats += [Beat(0.5, "wrist_other", (0, 0.05, 0)), Beat(1.0, "wrist_other", (0, 0.02, 0))]
        elif obj == "headphones":
            beats += [Beat(0.5, "overhead", (0, -0.05, -0.05), face=True, look="forward"), Beat(1.0, "overhead", (0, -0.12, -0.08), face=True, look="forward")]
        else:
            beats += [Beat(0.5, "eyes", (0, 0, 0.06), face=True, look="forward"), Beat(1.0, "eyes", (0, -0.01, 0.02), face=True, look="forward")]
    elif intent == "play":
        if obj == "flute":
            beats += [Beat(0.45, "mouth", (0, -0.01, 0.03), across=True, look="forward"),
                      Beat(1.0, "mouth", (0, -0.01, 0.03), across=True, look="forward")]
        elif obj == "gamecontroller":
            beats += [Beat(0.45, "chest", (0, -0.12, 0.28), face=True), Beat(1.0, "chest", (0, -0.12, 0.28), face=True)]
            wig.append(Wiggle(0.5, 1.0, "rotate", (1, 0, 0), 5.0, 2.0))
        else:  # train: push it along the table
            beats += [Beat(0.5, "grasp", (0, 0.0, 0.12)), Beat(1.0, "grasp", (side * 0.1, 0.0, 0.04))]
    elif intent == "fly":
        beats += [Beat(0.3, "eyes", (side * 0.1, 0.0, 0.35))]
        wig.append(Wiggle(0.3, 1.0, "translate", (1, 0.5, 0), _u(rng, 0.12, 0.2) * a, 0.8))
        wig.append(Wiggle(0.3, 1.0, "rotate", (0, 0, 1), 25.0, 0.8))
        beats += [Beat(1.0, "eyes", (side * 0.1, -0.05, 0.35))]
    elif intent == "on":
        beats += [Beat(0.4, "chest", (side * 0.1, 0.0, 0.4)), Beat(1.0, "chest", (side * 0.1, 0.0, 0.4))]
        wig.append(Wiggle(0.45, 1.0, "rotate", (0, 1, 0), _u(rng, 15, 30), 0.8))
    elif intent == "cook":
        beats += [Beat(0.4, "grasp", (0, 0.12, 0.0)), Beat(1.0, "grasp", (0, 0.12, 0.0))]
        wig.append(Wiggle(0.45, 1.0, "translate", (0, 0.6, 1), 0.04, 2.0))
    elif intent in ("chop", "stamp", "staple") or (intent == "use" and obj in ("hammer", "stapler")):
        hz = {"chop": _u(rng, 1.5, 1.9), "stamp": 1.2, "staple": 1.5}.get(intent, 1.8)
        beats += [Beat(0.3, "grasp", (0, 0.12, 0.0)), Beat(1.0, "grasp", (0, 0.1, 0.0))]
        wig.append(Wiggle(0.3, 1.0, "translate", (0, 1, 0), 0.06 if intent != "chop" else 0.04, hz))
    elif intent == "screw":
        beats += [Beat(0.4, "overhead", (side * 0.1, 0.05, 0.25)), Beat(1.0, "overhead", (side * 0.1, 0.05, 0.25))]
        wig.append(Wiggle(0.45, 1.0, "rotate", (0, 1, 0), _u(rng, 30, 45), 2.0))
    elif intent == "shake":
        beats += [Beat(0.35, "chest", (side * 0.05, -0.1, 0.3)), Beat(1.0, "chest", (side * 0.05, -0.1, 0.3))]
        wig.append(Wiggle(0.38, 1.0, "translate", (0, 1, 0), _u(rng, 0.03, 0.05), _u(rng, 1.5, 1.9)))
    elif intent == "use":  # scissors, mouse, piggybank, doorknob
        if obj == "mouse":
            beats += [Beat(0.5, "grasp", (side * 0.1, 0, 0.06)), Beat(1.0, "grasp", (-side * 0.06, 0, 0.0))]
        elif obj == "piggybank":
            beats += [Beat(0.45, "ear", (-side * 0.0 + side * 0.12, -0.05, 0.1), look="forward"), Beat(1.0, "ear", (side * 0.12, -0.05, 0.1), look="forward")]
            wig.append(Wiggle(0.5, 1.0, "translate", (0, 1, 0), 0.03, 1.8))
        elif obj == "doorknob":
            beats += [Beat(0.3, "grasp", (0, 0.1, 0.02)), Beat(1.0, "grasp", (0, 0.1, 0.02))]
            wig.append(Wiggle(0.35, 1.0, "rotate", (0, 0, 1), 40.0, 1.2))
        else:  # scissors
            beats += [Beat(0.4, "chest", (side * 0.05, -0.05, 0.35)), Beat(1.0, "chest", (side * 0.05, -0.05, 0.35))]
            wig.append(Wiggle(0.45, 1.0, "rotate", (0, 0, 1), 6.0, 2.0))
    else:
        raise ValueError(f"no choreography for intent {intent!r}")
    return t
