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
# Actions that take a big (two-handed) object in both hands; other actions take it in one.
BIG_OBJECT_TWO_HANDED_ACTIONS = ("lift", "pass", "inspect")


def grasps_with_both_hands(intent: str, obj: str, two_handed_object: bool) -> bool:
    """The hand rule of the data and of `hands: auto`: both hands for the two-handed pairs, and for
    lift, pass and inspect of an object that needs two hands; one hand otherwise."""
    return (intent, obj) in TWO_HANDED_PAIRS or (two_handed_object and intent in BIG_OBJECT_TWO_HANDED_ACTIONS)


# Actions where the second hand works on the object while one hand holds it (the object stays
# rigidly in the holding hand; the other hand's motion is choreography only).
ASSISTED_PAIRS: frozenset[tuple[str, str]] = frozenset(
    {("peel", "banana"), ("clean", "eyeglasses"), ("open", "waterbottle"), ("set", "alarmclock"),
     ("chop", "knife")}
)


# ---- intents in words (free text: service.intents) ----------------------------------------------
# GRAB's compound action words spelled out for the text model: what the bundle's intent embeddings
# were computed from (model_export.text_encoder); every other word is used as is.
INTENT_PHRASES: dict[str, str] = {"takepicture": "take a picture", "on": "switch on", "offhand": "hand off"}

# How an object is said in a sentence.
OBJECT_WORDS: dict[str, str] = {
    "alarmclock": "alarm clock", "waterbottle": "water bottle", "wineglass": "wine glass", "eyeglasses": "glasses",
    "gamecontroller": "game controller", "fryingpan": "frying pan", "lightbulb": "light bulb",
    "piggybank": "piggy bank", "doorknob": "door knob", "mouse": "computer mouse", "airplane": "toy airplane",
    "train": "toy train",
}

# Each use-action said with each of its objects ({o}: the object's words), and the basic intents
# described: with the intent's own words, the phrasings a free-text intent is compared with.
ACTION_TEMPLATES: dict[str, str] = {
    "drink": "drink from the {o}", "pour": "pour from the {o}", "toast": "toast with the {o}",
    "eat": "eat the {o}", "peel": "peel the {o}", "brush": "brush with the {o}", "squeeze": "squeeze the {o}",
    "see": "look through the {o}", "takepicture": "take a picture with the {o}",
    "browse": "browse the photos on the {o}", "wear": "wear the {o}", "clean": "clean the {o}",
    "call": "make a call on the {o}", "play": "play the {o}", "fly": "fly the {o}", "on": "switch on the {o}",
    "cook": "cook with the {o}", "chop": "chop with the {o}", "use": "use the {o}", "staple": "staple with the {o}",
    "stamp": "stamp with the {o}", "screw": "screw in the {o}", "shake": "shake the {o}", "open": "open the {o}",
    "set": "set the {o}",
}
# More ways to say some actions (added while tuning on tests/data/paraphrases_tuning.json).
ACTION_TEMPLATES_MORE: dict[str, str] = {"wear": "put on the {o}", "toast": "clink the {o}"}
PAIR_TEMPLATES: dict[tuple[str, str], str] = {("see", "alarmclock"): "look at the alarm clock"}
BASIC_TEMPLATES: dict[str, tuple[str, ...]] = {
    "pass": ("give the object to another person", "hand the object over to someone"),
    "offhand": ("move the object to the other hand",),
    "lift": ("lift the object up",),
    "inspect": ("inspect the object", "look closely at the object"),
}


def _templates() -> dict[str, tuple[str, ...]]:
    out = dict(BASIC_TEMPLATES)
    for action, objects in USE_ACTIONS.items():
        forms = [ACTION_TEMPLATES[action]] + ([ACTION_TEMPLATES_MORE[action]] if action in ACTION_TEMPLATES_MORE else [])
        out[action] = tuple(PAIR_TEMPLATES.get((action, o)) if (action, o) in PAIR_TEMPLATES and form is forms[0]
                            else form.format(o=OBJECT_WORDS.get(o, o)) for form in forms for o in objects)
    return out


INTENT_TEMPLATES: dict[str, tuple[str, ...]] = _templates()


def nearest(name: str, choices: tuple[str, ...], n: int = 3) -> list[str]:
    """The closest valid names, for error messages."""
    return difflib.get_close_matches(name.lower(), choices, n=n, cutoff=0.0)[:n]


def is_known_pair(intent: str, obj: str) -> bool:
    return (intent, obj) in _PAIR_SET


_PAIR_SET = frozenset(PAIRS)
