"""GRAB's objects, intents and intent-object pairs: the one definition the whole project imports.

Facts from GRAB (Taheri et al., ECCV 2020), described in docs/ARCHITECTURE.md, "Vocabulary", so that a
model trained on the open synthetic data or on GRAB speaks the same language.
"""

from __future__ import annotations

import difflib

OBJECTS: tuple[str, ...] = (
    "airplane", "alarmclock", "apple", "banana", "binoculars", "bowl", "camera", "cubelarge",
    "cubemedium", "cubesmall", "cup", "cylinderlarge", "cylindermedium", "cylindersmall",
    "doorknob", "duck", "elephant", "eyeglasses", "flashlight", "flute", "fryingpan",
    "gamecontroller", "hammer", "hand", "headphones", "knife", "lightbulb", "mouse", "mug", "phone",
    "piggybank", "pyramidlarge", "pyramidmedium", "pyramidsmall", "scissors", "spherelarge",
    "spheremedium", "spheresmall", "stamp", "stanfordbunny", "stapler", "teapot", "toothbrush",
    "toothpaste", "toruslarge", "torusmedium", "torussmall", "train", "watch", "waterbottle",
    "wineglass",
)

# The basic intents; `use` is split into GRAB's action words below.
BASIC_INTENTS: tuple[str, ...] = ("pass", "offhand", "lift", "inspect")

# GRAB's use-action words and the objects each is seen with.
USE_ACTIONS: dict[str, tuple[str, ...]] = {
    "drink": ("cup", "mug", "bowl", "wineglass", "waterbottle"),
    "pour": ("cup", "teapot", "bowl"),
    "toast": ("wineglass", "mug"),
    "eat": ("apple", "banana"),
    "peel": ("banana",),
    "brush": ("toothbrush",),
    "squeeze": ("toothpaste",),
    "see": ("binoculars", "alarmclock"),
    "takepicture": ("camera",),
    "browse": ("camera",),
    "wear": ("eyeglasses", "headphones", "watch"),
    "clean": ("eyeglasses",),
    "call": ("phone",),
    "play": ("flute", "gamecontroller", "train"),
    "fly": ("airplane",),
    "on": ("flashlight",),
    "cook": ("fryingpan",),
    "chop": ("knife",),
    "use": ("hammer", "scissors", "mouse", "piggybank", "stapler", "doorknob"),
    "staple": ("stapler",),
    "stamp": ("stamp",),
    "screw": ("lightbulb",),
    "shake": ("waterbottle",),
    "open": ("waterbottle",),
    "set": ("alarmclock",),
}

INTENTS: tuple[str, ...] = BASIC_INTENTS + tuple(USE_ACTIONS)

# Every (intent, object) pair the synthetic data covers: the basic intents with every object, and
# each use-action with its objects.
PAIRS: tuple[tuple[str, str], ...] = tuple(
    [(intent, obj) for intent in BASIC_INTENTS for obj in OBJECTS]
    + [(action, obj) for action, objs in USE_ACTIONS.items() for obj in objs]
)

# Actions performed with both hands by nature (docs/ARCHITECTURE.md, "Vocabulary"); offhand uses both in turn.
TWO_HANDED_PAIRS: frozenset[tuple[str, str]] = frozenset(
    {
        ("see", "binoculars"), ("takepicture", "camera"), ("play", "flute"),
        ("play", "gamecontroller"), ("wear", "headphones"), ("wear", "eyeglasses"),
    }
)
# Actions where the second hand works on the object while one hand holds it (the object stays
# rigidly in the holding hand; the other hand's motion is choreography only).
ASSISTED_PAIRS: frozenset[tuple[str, str]] = frozenset(
    {("peel", "banana"), ("clean", "eyeglasses"), ("open", "waterbottle"), ("set", "alarmclock"),
     ("chop", "knife")}
)


def nearest(name: str, choices: tuple[str, ...], n: int = 3) -> list[str]:
    """The closest valid names, for error messages."""
    return difflib.get_close_matches(name.lower(), choices, n=n, cutoff=0.0)[:n]


def is_known_pair(intent: str, obj: str) -> bool:
    return (intent, obj) in _PAIR_SET


_PAIR_SET = frozenset(PAIRS)
