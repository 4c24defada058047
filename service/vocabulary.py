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
# More names a user may give an object, beyond the rule of object_names (from the tuning tables:
# "heave the big ball up", "serve tea from the pot", "clean the spectacles").
OBJECT_ALIASES: dict[str, tuple[str, ...]] = {
    "airplane": ("plane", "toy plane"), "flashlight": ("torch",), "fryingpan": ("skillet",), "toothpaste": ("tube",),
    "duck": ("rubber duck",), "cubelarge": ("box",), "cubemedium": ("box",), "cubesmall": ("box",),
    "spherelarge": ("ball",), "spheremedium": ("ball",), "spheresmall": ("ball",), "teapot": ("pot",),
    "eyeglasses": ("spectacles",),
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
# More ways to say each action: the verbs users said for it in the tuning tables
# (tests/data/paraphrases_tuning*.json: "take a sip", "empty it", "slip on", "fry", "slice", "do a
# loop"...), each said with the object; round 4 added all but wear's and toast's first.
ACTION_TEMPLATES_MORE: dict[str, tuple[str, ...]] = {
    "drink": ("take a sip from the {o}",), "pour": ("empty the {o} out",),
    "toast": ("clink the {o}", "say cheers with the {o}"),
    "eat": ("bite into the {o}",), "peel": ("pull the peel off the {o}",), "brush": ("scrub the teeth with the {o}",),
    "see": ("look into the distance through the {o}",), "takepicture": ("snap a photo with the {o}",),
    "browse": ("scroll through the pictures on the {o}",), "wear": ("put on the {o}", "slip on the {o}"),
    "clean": ("polish the {o}",), "play": ("play a game with the {o}",),
    "fly": ("fly the {o} around", "make the {o} do loops in the air"), "on": ("light up the {o}",),
    "cook": ("fry food in the {o}",), "chop": ("slice food with the {o}", "chop vegetables with the {o}"),
    "staple": ("staple papers with the {o}",), "stamp": ("stamp a letter with the {o}",),
    "screw": ("twist the {o} into the socket",), "shake": ("give the {o} a shake",),
    "open": ("take the cap off the {o}",),
    "set": ("set the wake-up time on the {o}",),
}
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
# What each vessel holds: a user often names the drink, not the vessel ("sip the coffee", "sip some
# wine", "pour some tea": tuning tables), so drink and pour are also said with it.
CONTENTS: dict[str, str] = {"cup": "tea", "mug": "coffee", "wineglass": "wine", "waterbottle": "water", "bowl": "soup",
                            "teapot": "tea"}
CONTENT_TEMPLATES: dict[str, str] = {"drink": "drink the {c} from the {o}", "pour": "pour the {c} out of the {o}"}
PAIR_TEMPLATES: dict[tuple[str, str], str] = {("see", "alarmclock"): "look at the alarm clock"}
# `use` is GRAB's word for each tool's own job, so it is described per tool ("use the mouse for its
# job" lost "move the cursor with the mouse" to offhand in paraphrases_tuning4.json).
PAIR_DESCRIPTIONS: dict[tuple[str, str], str] = {
    ("see", "alarmclock"): "look at the time on the alarm clock",
    ("use", "hammer"): "hit a nail with the hammer", ("use", "scissors"): "cut paper with the scissors",
    ("use", "mouse"): "click and move the computer mouse", ("use", "piggybank"): "put a coin into the piggy bank",
    ("use", "stapler"): "press down on the stapler", ("use", "doorknob"): "turn the door knob to open the door",
}
# The basic intents fit every object, so their phrasings do not name one (a phrase naming the
# request's object matched any text that names it: 122/138 tuning rows against 131 without). Round 4
# added the verbs users said for them ("pass the bowl", "pick up the knife", "examine the mug", "look
# over the headphones", "check out the stapler", "check the train for damage", "turn it and study
# it"; and "throw it to someone"): without them "pick up the knife" was chop (and "pick up the X"
# another action for 30 of the 50 nameable objects), 278/293 tuning rows against 285.
BASIC_TEMPLATES: dict[str, tuple[str, ...]] = {
    "pass": ("give the object to another person", "hand the object over to someone", "pass the object to someone",
             "throw the object to someone"),
    "offhand": ("move the object to the other hand",),
    "lift": ("lift the object up", "pick the object up"),
    "inspect": ("inspect the object", "examine the object", "look closely at the object", "look the object over",
                "check the object out", "turn the object around and study it", "check the object for damage"),
}


def _pair_phrases() -> dict[tuple[str, str], tuple[str, ...]]:
    out = {}
    for action, objects in USE_ACTIONS.items():
        forms = [ACTION_TEMPLATES[action], *ACTION_TEMPLATES_MORE.get(action, ()), ACTION_DESCRIPTIONS[action]]
        for o in objects:
            phrases = [form.format(o=OBJECT_WORDS.get(o, o)) for form in forms]
            phrases[0] = PAIR_TEMPLATES.get((action, o), phrases[0])
            phrases[-1] = PAIR_DESCRIPTIONS.get((action, o), phrases[-1])
            if action in CONTENT_TEMPLATES and o in CONTENTS:
                phrases.append(CONTENT_TEMPLATES[action].format(o=OBJECT_WORDS.get(o, o), c=CONTENTS[o]))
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
