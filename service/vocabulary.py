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
# More names a user may give an object, beyond the rule of object_names (from the tuning tables).
OBJECT_ALIASES: dict[str, tuple[str, ...]] = {
    "airplane": ("plane", "toy plane"), "flashlight": ("torch",), "fryingpan": ("skillet",), "toothpaste": ("tube",),
    "duck": ("rubber duck",), "cubelarge": ("box",), "cubemedium": ("box",), "cubesmall": ("box",),
}
_SIZES = ("large", "medium", "small")


def object_names(obj: str) -> tuple[str, ...]:
    """How a text may name the object: its name, its words and their last word ("alarm clock",
    "clock"), a shape with its size ("large cube", "cube"), "bunny", and OBJECT_ALIASES. None for
    `hand`, whose name is a basic intent's word ("hand it over")."""
    if obj == "hand" or obj not in OBJECTS:
        return ()
    words = OBJECT_WORDS.get(obj, obj)
    names = [obj, words, words.split()[-1]]
    for size in _SIZES:
        if obj.endswith(size):
            names += [f"{size} {obj[:-len(size)]}", obj[:-len(size)]]
    if obj == "stanfordbunny":
        names += ["stanford bunny", "bunny"]
    return tuple(dict.fromkeys(names + list(OBJECT_ALIASES.get(obj, ()))))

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
# What each action does, in a sentence (issue 16 part 3, tuned on paraphrases_tuning.json and
# paraphrases_tuning2.json: e.g. "raise a glass" and "say cheers" were taken for drink).
ACTION_DESCRIPTIONS: dict[str, str] = {
    "drink": "take a drink from the {o}", "pour": "pour a drink out of the {o}",
    "toast": "raise the {o} and say cheers", "eat": "take a bite of the {o}", "peel": "peel the skin off the {o}",
    "brush": "brush your teeth with the {o}", "squeeze": "squeeze toothpaste out of the {o}",
    "see": "look at something far away through the {o}", "takepicture": "take a photo with the {o}",
    "browse": "look at the photos on the {o}", "wear": "put the {o} on", "clean": "wipe the {o} clean",
    "call": "talk to someone on the {o}", "play": "play with the {o}", "fly": "fly the {o} through the air",
    "on": "turn on the {o}", "cook": "cook food in the {o}", "chop": "cut food with the {o}",
    "use": "use the {o} for its job", "staple": "fasten papers together with the {o}",
    "stamp": "press the {o} onto paper", "screw": "screw the {o} into the lamp",
    "shake": "shake the {o} up and down", "open": "open the cap of the {o}", "set": "set the alarm on the {o}",
}
PAIR_TEMPLATES: dict[tuple[str, str], str] = {("see", "alarmclock"): "look at the alarm clock"}
PAIR_DESCRIPTIONS: dict[tuple[str, str], str] = {("see", "alarmclock"): "look at the time on the alarm clock"}
# The basic intents fit every object, so their phrasings do not name one (a phrase naming the
# request's object matched any text that names it: 122/138 tuning rows against 131 without).
BASIC_TEMPLATES: dict[str, tuple[str, ...]] = {
    "pass": ("give the object to another person", "hand the object over to someone"),
    "offhand": ("move the object to the other hand",),
    "lift": ("lift the object up",),
    "inspect": ("inspect the object", "look closely at the object"),
}


def _pair_phrases() -> dict[tuple[str, str], tuple[str, ...]]:
    out = {}
    for action, objects in USE_ACTIONS.items():
        forms = [ACTION_TEMPLATES[action], *([ACTION_TEMPLATES_MORE[action]] if action in ACTION_TEMPLATES_MORE else []),
                 ACTION_DESCRIPTIONS[action]]
        for o in objects:
            phrases = [form.format(o=OBJECT_WORDS.get(o, o)) for form in forms]
            phrases[0] = PAIR_TEMPLATES.get((action, o), phrases[0])
            phrases[-1] = PAIR_DESCRIPTIONS.get((action, o), phrases[-1])
            out[action, o] = tuple(phrases)
    return out


# (use-action, object) -> the phrasings of the action with that object.
PAIR_PHRASES: dict[tuple[str, str], tuple[str, ...]] = _pair_phrases()
# intent -> all its phrasings (a use-action's with each of its objects).
INTENT_TEMPLATES: dict[str, tuple[str, ...]] = {
    **BASIC_TEMPLATES, **{a: tuple(p for o in objs for p in PAIR_PHRASES[a, o]) for a, objs in USE_ACTIONS.items()}}


def object_intents(obj: str | None) -> tuple[str, ...]:
    """The intents that make sense for an object: the basic intents and the object's own use-actions
    (GRAB's pairs); every intent for an object outside the vocabulary (an upload) or none."""
    if obj not in OBJECTS:
        return INTENTS
    return BASIC_INTENTS + tuple(a for a, objs in USE_ACTIONS.items() if obj in objs)


def nearest(name: str, choices: tuple[str, ...], n: int = 3) -> list[str]:
    """The closest valid names, for error messages."""
    return difflib.get_close_matches(name.lower(), choices, n=n, cutoff=0.0)[:n]


def is_known_pair(intent: str, obj: str) -> bool:
    return (intent, obj) in _PAIR_SET


_PAIR_SET = frozenset(PAIRS)
