"""prompter=template: the seed's prompt rules (Figure 3.2) and entity format (Figure 3.3), applied
deterministically instead of by an LLM.

Object types come from the base prompt ("<verb> the <grasp> <preposition> the <target>"); colours from
the prompt where it names them, else from the images: the grasped object is the colour blob that moves
between the initial scenes (the seed varies only its pose), the target the largest still blob that does
not touch the image border (background surfaces do).
"""
from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

from plugins.common.palette import PALETTE, colour_blobs
from registry.artifacts import Prompts
from registry.contracts import PrompterPlugin
from registry.options import InputError, check

_PREPS = ["on top of", "next to", "into", "onto", "under", "inside", "over", "in", "on", "beside"]
_COLOURS = "|".join(PALETTE)
_PATTERN = re.compile(
    rf"^(?P<verb>\w+)\s+(?:the\s+)?(?:(?P<gc>{_COLOURS})\s+)?(?P<grasp>.+?)\s+"
    rf"(?P<prep>{'|'.join(_PREPS)})\s+(?:the\s+)?(?:(?P<tc>{_COLOURS})\s+)?(?P<target>.+?)\.?$"
)

# what the final action looks like, by the base prompt's verb (Figure 3.2: "a gentle set-down on
# contact, or a coordinated single-axis tilt")
_FINAL = {
    "place": "descends only at the final moment and is placed {prep} the {target} with a single, gentle set-down",
    "put": "descends only at the final moment and is placed {prep} the {target} with a single, gentle set-down",
    "stack": "descends only at the final moment and settles {prep} the {target} with a single, gentle set-down",
    "align": "descends only at the final moment and is set down {prep} the {target}, aligned with it, in one gentle motion",
    "insert": "slides {prep} the {target} in one smooth, straight motion until it is fully inside",
    "hang": "is lowered so that its hook passes over the {target} and it hangs freely, in one smooth motion",
    "pour": "holds its elevated position above the {target} and performs a single smooth tilt about one axis to pour",
}
# a substance named as the thing to move stands for the vessel that holds it ("Pour water into the teacup")
_VESSELS = {"water": "pitcher", "milk": "pitcher", "juice": "pitcher", "tea": "teapot", "coffee": "coffee pot"}
_DEFAULT_FINAL = "completes the task {prep} the {target} in a single smooth motion"


class PromptError(InputError):
    """A base prompt (or the images beside it) the template cannot read; the message names the stage
    ("prompter: ..."), the flow reports it as one line and exits with code 2."""


def parse_base_prompt(base: str) -> dict[str, str | None]:
    m = _PATTERN.match(base.strip().lower())
    if not m:
        raise PromptError(f"prompter: cannot read '<verb> the <object> <preposition> the <target>' "
                          f"from the base prompt '{base}'")
    return m.groupdict()


def moving_and_still_colours(images: list[np.ndarray]) -> tuple[str | None, str | None]:
    """(colour of the blob that moves across the images, colour of the largest still inner blob)."""
    tracks: dict[str, list[np.ndarray]] = {}
    areas: dict[str, int] = {}
    h, w = images[0].shape[:2]
    for k, img in enumerate(images):
        best: dict[str, tuple[int, np.ndarray]] = {}
        for colour, area, c in colour_blobs(img):
            if colour not in best or area > best[colour][0]:
                best[colour] = (area, c)
        for colour, (area, c) in best.items():
            tracks.setdefault(colour, []).append(c)
            if k == 0:
                areas[colour] = area
    spread = {c: float(np.linalg.norm(np.std(v, axis=0))) for c, v in tracks.items() if len(v) > 1}
    moving = max(spread, key=spread.get) if spread else None
    still = [c for c in areas if c != moving and not _touches_border(images[0], c, h, w)]
    target = max(still, key=areas.get) if still else None
    return moving, target


def _touches_border(img: np.ndarray, colour: str, h: int, w: int) -> bool:
    from plugins.common.palette import name_pixels

    names = name_pixels(img)
    idx = PALETTE.index(colour)
    border = np.concatenate([names[0], names[-1], names[:, 0], names[:, -1]])
    return bool((border == idx).mean() > 0.05)


def extend(grasp: str, target: str, verb: str, prep: str, strings: int = 4) -> str:
    final = _FINAL.get(verb, _DEFAULT_FINAL).format(prep=prep, target=target)
    p1 = (
        f"A {grasp} and a {target} sit on a tabletop. "
        "No hands, no human figures, no body parts appear at any time. "
        "The video opens with the scene perfectly static. "
        f"{strings} thin semi-transparent strings descend visibly from the top of the frame and attach to "
        f"its rim and handle; no strings touch any other object. "
        f"The {grasp} stays motionless while they attach, and the {target} remains motionless throughout. "
        "Only then does it rise along a smooth arched path, reaching a peak clearance of at least 1.5 times "
        "its own height and at minimum 25 centimeters near the midpoint, clearly airborne. "
        f"It moves unidirectionally toward the {target}, never grazing any surface. "
        f"After the arc, it {final}, in continuous frame-by-frame motion."
    )
    p2 = (
        f"The {grasp} rests {prep} the {target}, with its exact shape and color, under a static camera "
        "and unchanged lighting. The video ends immediately upon task completion."
    )
    return p1 + "\n\n" + p2


_ENTITY = re.compile(rf"^A ((?:{_COLOURS}) [\w ]+?) and a ((?:{_COLOURS}) [\w ]+?) sit on")


def extract_entities(extended: str) -> tuple[str, str]:
    """Figure 3.3 on the extended prompt alone: 'Grasp: <c> <t>' and 'Target: <c> <t>'."""
    m = _ENTITY.match(extended)
    if not m:
        raise PromptError("prompter: the extended prompt does not open by naming the two objects")
    return m.group(1), m.group(2)


class TemplatePrompter(PrompterPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        strings: int = 4  # puppet strings the extended prompt describes
        grasp_type: str | None = None  # for prompts that name the content, not the vessel ("pour water")
        target_type: str | None = None

        def __post_init__(self):
            check(self.strings >= 1, "strings", f"must be >= 1, got {self.strings}")
            for k in ("grasp_type", "target_type"):
                v = getattr(self, k)
                check(v is None or bool(v.strip()), k, "must not be empty (null: read it from the prompt)")

    def expand(self, base_prompt: str, images: list[np.ndarray]) -> Prompts:
        parts = parse_base_prompt(base_prompt)
        moving, still = moving_and_still_colours(images) if images else (None, None)
        gc = parts["gc"] or moving
        tc = parts["tc"] or (still if still != gc else None)
        if gc is None or tc is None:
            raise PromptError(f"prompter: cannot tell the colours of the objects in '{base_prompt}' "
                              "from the images (is the grasped object moved between them?)")
        grasp = f"{gc} {self.opts.grasp_type or _VESSELS.get(parts['grasp'], parts['grasp'])}"
        target = f"{tc} {self.opts.target_type or parts['target']}"
        extended = extend(grasp, target, parts["verb"], parts["prep"], self.opts.strings)
        g, t = extract_entities(extended)
        return Prompts(base=base_prompt, extended=extended, grasp=g, target=t)
