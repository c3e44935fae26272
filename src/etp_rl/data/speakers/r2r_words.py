"""The word lists shared by the R2R clause miner, the clause speaker and the faithfulness checker.

Every word of an R2R instruction that names a place, an object, a colour, a direction or an ordinal falls in
one of these lists. Words a house can hold map to house facts (room types, catalog categories, door kinds);
words it cannot hold (stairs, a pool, a statue, ...) map to the reason a clause naming them is unusable.
Multi-word phrases are matched longest first (``match_phrases``).
"""

from __future__ import annotations

import re

__all__ = [
    "COLOUR_WORDS",
    "DOOR_WORDS",
    "NUMBER_WORDS",
    "OBJECT_PHRASES",
    "ORDINAL_WORDS",
    "PLURAL_OBJECTS",
    "ROOM_PHRASES",
    "UNUSABLE",
    "is_adverbial_right",
    "match_phrases",
    "turns_around",
    "words",
]

# phrase -> house room type
ROOM_PHRASES: dict[str, str] = {
    "hallway": "hallway", "hall": "hallway", "corridor": "hallway", "hall way": "hallway",
    "living room": "living room", "family room": "living room", "sitting room": "living room",
    "sitting area": "living room", "living area": "living room", "lounge": "living room", "den": "living room",
    "dining room": "dining room", "dining area": "dining room", "dining": "dining room", "living": "living room",
    "dinning room": "dining room", "kitchen": "kitchen", "bedroom": "bedroom", "bed room": "bedroom",
    "bathroom": "bathroom", "bath room": "bathroom", "restroom": "bathroom", "washroom": "bathroom",
    "powder room": "bathroom", "office": "office", "study": "office", "laundry room": "laundry room",
    "laundry": "laundry room", "utility room": "laundry room", "closet": "closet", "walk in closet": "closet",
}

# phrase -> house categories it may name (the first word of a plural phrase is its singular)
OBJECT_PHRASES: dict[str, tuple[str, ...]] = {
    "table": ("table", "dining table", "coffee table", "kitchen island"),
    "dining table": ("dining table",), "dining room table": ("dining table",), "kitchen table": ("table", "dining table", "coffee table", "kitchen island"),
    "coffee table": ("coffee table",), "island": ("kitchen island",), "kitchen island": ("kitchen island",),
    "couch": ("couch",), "sofa": ("couch",), "couches": ("couch",), "sofas": ("couch",),
    "chair": ("chair", "armchair", "office chair"), "chairs": ("chair",), "armchair": ("armchair",),
    "arm chair": ("armchair",), "office chair": ("office chair",), "stool": ("stool",), "stools": ("stool",),
    "bar stools": ("stool",), "barstools": ("stool",), "bed": ("bed",), "sink": ("sink",), "sinks": ("sink",),
    "fireplace": ("fireplace",), "fire place": ("fireplace",), "rug": ("rug",), "carpet": ("rug",),
    "counter": ("counter",), "kitchen counter": ("counter",), "countertop": ("counter",), "desk": ("desk",),
    "painting": ("painting",), "picture": ("painting",), "paintings": ("painting",), "pictures": ("painting",),
    "mirror": ("mirror",), "window": ("window",), "windows": ("window",), "plant": ("plant",),
    "plants": ("plant",), "potted plant": ("plant",), "piano": ("piano",), "tv": ("tv",),
    "television": ("tv",), "bookshelf": ("bookshelf",), "bookcase": ("bookshelf",), "shelves": ("bookshelf", "shelf"),
    "shelf": ("shelf", "bookshelf"), "bookshelves": ("bookshelf",), "fridge": ("fridge",),
    "refrigerator": ("fridge",), "stove": ("stove",), "toilet": ("toilet",), "bathtub": ("bathtub",),
    "tub": ("bathtub",), "shower": ("shower",), "wardrobe": ("wardrobe",), "nightstand": ("nightstand",),
    "night stand": ("nightstand",), "cabinet": ("cabinet",), "cabinets": ("cabinet",),
    "washing machine": ("washing machine",), "washer": ("washing machine",), "dryer": ("dryer",),
    "lamp": ("lamp",), "floor lamp": ("lamp",), "dresser": ("dresser",), "bench": ("bench",),
    "column": ("column",), "columns": ("column",), "pillar": ("column",), "pillars": ("column",),
    "ottoman": ("ottoman",), "tables": ("table", "dining table", "coffee table"), "beds": ("bed",),
    "desks": ("desk",), "mirrors": ("mirror",), "counters": ("counter",), "armchairs": ("armchair",),
    "benches": ("bench",), "lamps": ("lamp",), "dressers": ("dresser",), "toilets": ("toilet",),
}
PLURAL_OBJECTS = frozenset({"tables", "beds", "desks", "mirrors", "counters", "armchairs", "benches", "lamps",
                            "dressers", "toilets", "couches", "sofas", "chairs", "stools", "bar stools", "barstools", "sinks", "paintings",
                            "pictures", "windows", "plants", "shelves", "bookshelves", "cabinets", "columns",
                            "pillars"})

# a crossing between rooms: "door" is a real door, the others any gap in a wall (door or open-plan opening)
DOOR_WORDS: dict[str, str] = {"door": "door", "doors": "door", "doorway": "opening", "archway": "opening", "arch": "opening",
                              "opening": "opening", "entryway": "opening", "entrance": "opening",
                              "door way": "opening", "entry way": "opening", "doorways": "opening", "door frame": "opening", "doorframe": "opening"}
COLOUR_WORDS: dict[str, str] = {
    "white": "white", "black": "black", "grey": "grey", "gray": "grey", "brown": "brown", "beige": "beige",
    "tan": "beige", "red": "red", "blue": "blue", "green": "green", "yellow": "yellow", "orange": "orange",
    "pink": "pink", "purple": "purple",
}
ORDINAL_WORDS = frozenset({"first", "second", "third", "fourth", "fifth", "sixth", "seventh", "last", "nd", "rd",
                           "th", "1st", "2nd", "3rd", "4th", "final"})
NUMBER_WORDS = frozenset({"two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "couple", "both",
                          "several", "one", "twenty", "fifteen", "dozen", "hundred", "half"} |
                         {str(i) for i in range(100)})

_STAIRS = ("stairs stair staircase staircases stairway stairwell stairways steps step landing banister railing "
           "railings rail handrail guardrail upstairs downstairs flight floor level levels elevator elevators "
           "escalator ladder storey story top bottom loft basement attic balcony mezzanine stiars stars spiral "
           "upper lower ascend descend ascending descending climb")
_OUTSIDE = ("patio porch deck pool yard backyard garden outside outdoor outdoors exterior garage grass lawn terrace "
            "sidewalk driveway street courtyard gate fence pathway walkway path beach tree trees bush plants "
            "jacuzzi hot tub sauna spa hammock grill bbq fountain veranda building house home lobby foyer")
_ROOMS = ("bar gym exercise fitness workout theater theatre cinema movie library pantry reception conference "
          "nursery game billiards billiard arcade wine cellar studio chapel church altar ballroom salon gallery "
          "kitchenette bath master guest storage mudroom sunroom alcove nook lounge")
_OBJECTS = ("statue sculpture vase chandelier clock guitar piano drum drums fan light lights poster artwork "
            "art photo photos photograph portrait tapestry curtain curtains blinds screen computer "
            "printer treadmill bicycle bike machine machines pool ping pong foosball massage elevator christmas "
            "thermostat sign plaque flag flowers flower pot pots basket baskets towel towels oven microwave "
            "dishwasher trash garbage bin bins locker lockers shoes coat hanger hooks mat doormat runner "
            "stand console credenza hutch buffet armoire chest drawers drawer vanity bust head animal horse "
            "zebra giraffe bear cow dog deer cheetah leopard bird man woman men women lady ladies girl boy "
            "marilyn sailboat ship boat car tire rope ropes partition divider wall walls ceiling pew pews "
            "loveseat recliner rocking chaise sectional settee futon cushion pillow pillows rack wreath "
            "mosaic globe candle candles tile tiles radiator vent heater stove fireplace glass sliding french "
            "wood wooden marble stone brick metal leather wicker iron granite concrete tiled carpeted hardwood "
            "double large small big long short little tall narrow wide huge giant tiny larger smaller bigger "
            "round square circular oval rectangular arched curved dark light bright striped checkered framed "
            "hanging mounted open opened closed shut empty "
            "bushes beam beams decorations decoration dividers enerskin loungers lounger portraits stall structure "
            "support tops frames frame nest unit thing seat marbled paneled labeled marked says indoors "
            "counter table")
_COUNT = "pair set row"
# word -> why a clause naming it cannot be said of a one-storey house path (first list wins)
UNUSABLE: dict[str, str] = {}
for _reason, _ws in (("stairs or another floor", _STAIRS), ("outdoors or outside the house", _OUTSIDE),
                     ("a room type the house has not", _ROOMS), ("an object or attribute the house has not", _OBJECTS),
                     ("a count or distance the path description does not record", _COUNT)):
    for _w in _ws.split():
        UNUSABLE.setdefault(_w, _reason)
# words that are slots or safe literal words take precedence over the lists above
for _w in ("table", "counter", "fireplace", "piano", "stove", "wall", "walls"):
    UNUSABLE.pop(_w, None)

_WORD = re.compile(r"[a-z0-9']+")
_ADVERB_NEXT = frozenset({"there", "here", "in", "at", "by", "next", "before", "after", "outside", "inside", "past",
                          "behind", "beside", "where", "when", "as", "into", "under", "between", "near", "on",
                          "through", "up", "to", "of", "away", "now", "beneath", "underneath", "across", "around",
                          "below", "above", "along", "out", "then", "and", "onto", "until", "against"})


def words(text: str) -> list[str]:
    """Lower-case word tokens, apostrophes kept (``"you'll"``)."""
    return _WORD.findall(text.lower())


def is_adverbial_right(toks: list[str], i: int) -> bool:
    """``toks[i] == "right"`` used as an adverb ("right there", "right in front of") or ``left`` as a verb
    ("once you have left the room"), not a direction."""
    w = toks[i]
    nxt = toks[i + 1] if i + 1 < len(toks) else ""
    prev = toks[i - 1] if i else ""
    if w == "right":
        return nxt in _ADVERB_NEXT and prev not in ("your", "the", "turn", "a", "go", "hard", "sharp", "slight",
                                                     "slightly", "veer", "bear", "make", "take", "to", "head",
                                                     "immediate", "immediately", "far", "and")
    if w == "left":
        return prev in ("have", "you've", "having", "you", "just", "ve") and nxt == "the"
    return False


def turns_around(toks: list[str], i: int) -> bool:
    """``toks[i] == "around"`` ends a turn-around phrase: "turn around", and with up to three words between,
    "turn of around", "turn all the way around"; not "turn left around the corner" (a side or a corner)."""
    if toks[i] != "around":
        return False
    for j in range(max(0, i - 4), i):
        if toks[j] in ("turn", "turning", "turns") and not set(toks[j + 1:i]) & {"left", "right", "{DIR}", "corner"}:
            return True
    return False


def match_phrases(toks: list[str], table: dict) -> list[tuple[int, int, str]]:
    """Non-overlapping ``(start, end, phrase)`` matches of ``table``'s phrases in ``toks``, longest first."""
    longest = max(len(p.split()) for p in table)
    out, i = [], 0
    while i < len(toks):
        for n in range(min(longest, len(toks) - i), 0, -1):
            p = " ".join(toks[i:i + n])
            if p in table:
                out.append((i, i + n, p))
                i += n
                break
        else:
            i += 1
    return out
