"""prompter=llm: the seed's two LLM prompts (its Section 3.2.1) sent to any OpenAI-compatible chat
endpoint. The seed used Gemini 2.5 Flash, whose OpenAI-compatible endpoint is the default.

1. Figure 3.2: the base prompt and the reference image (``images[0]``; with ``images`` > 1, more of the
   initial scenes too) -> the extended video prompt, two paragraphs of prose;
2. Figure 3.3: the extended prompt alone (as in the seed) -> ``Grasp: <basic_color> <object_type>`` and
   ``Target: ...``, checked against the seed's colour palette (the colour segmenter finds objects by it).

An answer that cannot be used (not the chat-completions JSON, empty, no entity lines, a colour outside
the palette) is a ``PromptError`` naming the endpoint and what was wrong; so is an HTTP error.
"""
from __future__ import annotations

import base64
import io
import os
import re
from dataclasses import dataclass

import numpy as np

from plugins.common.palette import PALETTE
from plugins.prompter.template import PromptError
from registry.artifacts import Prompts
from registry.contracts import PrompterPlugin
from registry.options import InputError, check

# Figure 3.2 of the seed, verbatim but for the markdown emphasis
EXTEND = """You are an expert at creating detailed prompts for image-to-video (I2V) generation models. Given this base prompt and reference image, generate a highly detailed extended prompt.

BASE PROMPT: {base_prompt}

CONSTRAINTS:

- NO hands, human figures, or body parts at any time
- Manipulated object retains identical shape, color, size, and material from first frame to last (no morphing, color shifts, or texture changes)
- All non-manipulated objects and the background remain perfectly static (no sliding, shifting, wobbling, warping)
- Static camera; smooth physically plausible motion; minimal single-axis rotations only
- Strings remain CONTINUOUSLY VISIBLE and taut throughout — they do NOT disappear during motion
- Video ENDS immediately upon task completion (no returning, resetting, or lowering back)

Output EXACTLY 2 SHORT PARAGRAPHS, 150–190 words total.

Paragraph 1 — String manipulation and motion (~130–160 words):

- Begin with ONE short sentence (≤ 25 words) that names the manipulated object (basic color + object type), the target object (basic color + object type), and the scene in a single brief phrase (e.g., "A blue ladle and a white bowl sit on a wooden tabletop."). No materials, patterns, or extra modifiers.
- Then write: "No hands, no human figures, no body parts appear at any time."
- The video opens with the scene perfectly static. Thin semi-transparent strings first descend visibly from the top of the frame and make contact with the manipulated object at specific points (state number and locations). No strings touch any other object. The manipulated object remains completely motionless during this attachment phase — no shift, lift, or rotation.
- State which non-manipulated objects remain completely motionless throughout the entire video.
- Only AFTER the strings have visibly attached does the manipulated object begin to move. Describe the subsequent motion as a single smooth arched trajectory:
  - The object rises along a smooth curved path off the surface, reaching a peak clearance of at least 1.5x its own height and at minimum 25 cm near the midpoint of the traversal — clearly airborne with visible empty space beneath it.
  - It moves unidirectionally toward the target along this arc, with no sharp transitions between rise and fall and no flat plateau between them.
  - Throughout the entire motion, the object maintains its elevated clearance from any surface or object beneath it — including the target — and never grazes, drags, scrapes, slides along, or hovers close to anything below it.
  - The object descends from this elevated path only at the final moment the task requires physical contact; if the task does not require contact (i.e., it is performed from above the target), the object holds its elevated position throughout the final action.
  - The final task action is performed in a single smooth motion (e.g., a gentle set-down on contact, or a coordinated single-axis tilt) with no back-and-forth or repeated strokes.
- Emphasize continuous visible frame-by-frame motion through space (no teleportation).

Paragraph 2 — Task completion (~20–30 words):

- The final accomplished state under a static camera with unchanged backdrop and lighting. The video ends immediately upon task completion.

Return ONLY the 2 paragraphs as flowing prose. No preamble, no headers, no bullet points, no numbered lists in the output."""

# Figure 3.3 of the seed, verbatim but for its line breaks
ENTITIES = """Entity Extraction Protocol
Identify two primary objects from the input prompt for structured interaction analysis.
REQUIRED ENTITIES:
1. GRASP OBJECT: The specific item being manipulated via strings.
2. TARGET OBJECT: The static object with which the grasp object interacts.
DESCRIPTIVE CONSTRAINTS:
• Use the format: <basic_color> <object_type>
• Color Palette: Only use red, orange, yellow, green, blue, purple, pink, white, gray, brown, or black.
• Strict Prohibition: No materials (e.g., "plastic"), patterns (e.g., "striped"), or shade modifiers (e.g., "light/dark").
• Precision: Example: "blue ladle" (Correct) vs. "light blue plastic ladle" (Incorrect).
INPUT PROMPT: {extended_prompt_text}
OUTPUT FORMAT:
Grasp: <description>
Target: <description>"""

# "Grasp: ..." and "Target: ..." labels, on one line (as Figure 3.3 shows them) or two, markdown or not
_LABEL = re.compile(r"\b(grasp|target)(?:\s+object)?\W*:", re.IGNORECASE)


def png_data_url(image: np.ndarray) -> str:
    """An RGB uint8 image as the ``data:image/png;base64,...`` URL the OpenAI vision format takes."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image, dtype=np.uint8)).save(buf, format="PNG")
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def user_message(text: str, images: list[np.ndarray]) -> list[dict]:
    content = [{"type": "text", "text": text}]
    content += [{"type": "image_url", "image_url": {"url": png_data_url(im)}} for im in images]
    return [{"role": "user", "content": content}]


def one_line(text: str, limit: int = 200) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[: limit - 3] + "..."


def answer_text(body, where: str) -> str:
    """The assistant's text of a chat-completions answer, or PromptError saying what is missing."""
    try:
        content = body["choices"][0]["message"]["content"]
    except (KeyError, IndexError, TypeError):
        raise PromptError(f"{where}: the answer has no choices[0].message.content "
                          f"(got {one_line(repr(body), 120)})") from None
    if isinstance(content, list):  # some servers answer in content parts
        content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
    if not isinstance(content, str) or not content.strip():
        raise PromptError(f"{where}: the answer's message content is empty")
    return content.strip()


def parse_entity(answer: str, role: str, where: str) -> str:
    """``<basic_color> <object_type>`` of ``role`` (grasp or target) from the Figure 3.3 answer, lowercase."""
    marks = list(_LABEL.finditer(answer))
    ends = [m.start() for m in marks[1:]] + [len(answer)]
    found = {m.group(1).lower(): re.sub(r"^\W+|\W+$", "", answer[m.end():e]) for m, e in zip(marks, ends)}
    if role not in found:
        raise PromptError(f"{where}: no '{role.capitalize()}: <basic_color> <object_type>' line in the "
                          f"answer '{one_line(answer, 120)}'")
    words = found[role].lower().replace("_", " ").split()
    if words and words[0] == "grey":  # the palette's spelling
        words[0] = "gray"
    if len(words) < 2 or words[0] not in PALETTE:
        raise PromptError(f"{where}: {role} '{found[role]}' is not '<basic_color> <object_type>' with a "
                          f"colour among {', '.join(PALETTE)}")
    return " ".join(words)


class LlmPrompter(PrompterPlugin):
    version = "1"

    @dataclass(frozen=True)
    class Options:
        base_url: str = "https://generativelanguage.googleapis.com/v1beta/openai"  # .../chat/completions
        model: str = "gemini-2.5-flash"  # the seed's
        api_key_env: str | None = "GEMINI_API_KEY"  # the variable holding the key; null: send none
        timeout_s: float = 120.0
        images: int = 1  # initial scenes sent with Figure 3.2 (the seed: the reference image alone)

        def __post_init__(self):
            check(self.base_url.startswith(("http://", "https://")), "base_url",
                  f"must be an http(s) URL, got '{self.base_url}'")
            check(bool(self.model.strip()), "model", "must not be empty")
            check(self.api_key_env is None or bool(self.api_key_env.strip()), "api_key_env",
                  "must name an environment variable (null: send no key)")
            check(self.timeout_s > 0, "timeout_s", f"must be > 0, got {self.timeout_s}")
            check(self.images >= 1, "images", f"must be >= 1, got {self.images}")

    @property
    def url(self) -> str:
        return self.opts.base_url.rstrip("/") + "/chat/completions"

    def preflight(self) -> None:
        env = self.opts.api_key_env
        if env and not os.environ.get(env):
            raise InputError(f"prompter.api_key_env: the environment variable {env} (the key for "
                             f"{self.opts.base_url}) is not set")

    def expand(self, base_prompt: str, images: list[np.ndarray]) -> Prompts:
        if not base_prompt or not base_prompt.strip():
            raise PromptError("prompter=llm: the base prompt is empty")
        if not images:
            raise PromptError("prompter=llm: no reference image to send with the base prompt")
        extended = self.ask(EXTEND.replace("{base_prompt}", base_prompt.strip()), images[: self.opts.images])
        answer = self.ask(ENTITIES.replace("{extended_prompt_text}", extended), [])
        where = f"prompter=llm ({self.url})"
        return Prompts(base=base_prompt, extended=extended, grasp=parse_entity(answer, "grasp", where),
                       target=parse_entity(answer, "target", where))

    def ask(self, text: str, images: list[np.ndarray]) -> str:
        """One chat-completions request; the answer's text, or PromptError naming the endpoint."""
        import httpx

        where = f"prompter=llm ({self.url})"
        env = self.opts.api_key_env
        headers = {"Authorization": f"Bearer {os.environ.get(env, '')}"} if env else {}
        body = {"model": self.opts.model, "messages": user_message(text, images)}
        try:
            r = httpx.post(self.url, json=body, headers=headers, timeout=self.opts.timeout_s)
        except httpx.HTTPError as e:  # refused, timed out, bad TLS: one line, no traceback
            raise PromptError(f"{where}: request failed: {one_line(e) or type(e).__name__}") from None
        if r.status_code != 200:
            raise PromptError(f"{where}: HTTP {r.status_code}: {one_line(r.text) or r.reason_phrase}")
        try:
            payload = r.json()
        except ValueError:
            raise PromptError(f"{where}: the answer is not JSON: {one_line(r.text, 120)}") from None
        return answer_text(payload, where)
