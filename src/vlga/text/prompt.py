"""The 6-view driving prompt in UniDriveVLA's nuScenes layout, as token ids.

Per view: ``<view tag>\\n<|vision_start|>`` + one ``<|image_pad|>`` per merged vision token +
``<|vision_end|>\\n``; then the chat turns: system prompt, user prompt with the navigation command and past
waypoints, and the opened assistant turn. The wording is UniDriveVLA's, so checkpoints fine-tuned on it see
the text they were trained on; each text piece is encoded on its own, as UniDriveVLA does (encoding the joined
string would merge newlines across pieces into different tokens).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from tokenizers import Tokenizer

# Prompt order of the view tags (UniDriveVLA's TARGET_SENSOR_ORDER).
VIEW_TOKENS = ("<FRONT_VIEW>", "<FRONT_LEFT_VIEW>", "<FRONT_RIGHT_VIEW>", "<BACK_LEFT_VIEW>",
               "<BACK_RIGHT_VIEW>", "<BACK_VIEW>")
# Batch camera (UniAD order: FRONT, FRONT_RIGHT, FRONT_LEFT, BACK, BACK_LEFT, BACK_RIGHT) shown at each slot.
VIEW_ORDER = (0, 2, 1, 4, 5, 3)
# Indexed by the batch's command (0 right, 1 left, 2 straight); padded to one width as in UniDriveVLA.
COMMAND_TEXT = ("TURN RIGHT ", "TURN LEFT  ", "GO STRAIGHT")

SYSTEM_PROMPT = (
    "\n"
    "Generalist Autonomous Driving Agent\n"
    "Role: You are an advanced, multimodal AI brain for an autonomous vehicle, capable of Perception, "
    "Reasoning, and Planning. Your goal is to drive safely, follow instructions, and deeply understand the "
    "dynamic world around you.\n"
    "\n"
    "Context & Coordinate System\n"
    "- Ego-Centric View: You are at the origin (0,0). The X-axis represents the lateral distance "
    "(perpendicular), and the Y-axis represents the longitudinal distance (forward).\n"
    "- Inputs: You receive multi-view visual observations (<FRONT_VIEW>, <BACK_VIEW>, etc.), historical "
    "ego-motion, and vehicle states (velocity, acceleration).\n"
    "\n"
    "Core Capabilities\n"
    "1. **Driving & Planning**:\n"
    "   - Objective: Generate a safe, comfortable, and feasible 3-second trajectory (6 waypoints, 0.5s "
    "interval).\n"
    "   - Constraints: Strictly adhere to traffic rules, avoid collisions, and respect kinematic limits.\n"
    "   - Output Format: A sequence of coordinates [(x1,y1), ..., (x6,y6)].\n"
    "\n"
    "2. **Reasoning & VQA** (Chain-of-Thought):\n"
    "   - Tasks: Analyze traffic scenes, explain causal logic (e.g., \"Why stop?\"), identify hazards, and "
    "answer queries about the environment (weather, road layout, traffic lights).\n"
    "   - Reasoning: Break down complex scenarios into step-by-step logic, grounding your answers in "
    "visual evidence.\n"
    "\n"
    "3. **Instruction Following & Grounding**:\n"
    "   - Tasks: Execute navigation commands (e.g., \"Park behind the red truck\") and ground textual "
    "descriptions to specific visual regions or objects.\n"
    "\n"
    "4. **Perception & World Modeling** (Future & Current State):\n"
    "   - Tasks: Detect and track objects, predict their future motion, and estimate 3D occupancy or scene "
    "geometry (Gaussian Splatting/Occ).\n"
    "   - Understanding: Map semantic elements (lanes, crossings) and dynamic agents into a coherent world "
    "model.\n"
    "\n"
    "Instructions\n"
    "- For **Planning** tasks: Output the \"Trajectory\".\n"
    "- For **QA/Reasoning** tasks: Provide a clear, logical, and helpful text response.\n"
    "- For **Perception** tasks: Output structured descriptions or specific formats as requested.\n"
    "\n"
    "Always prioritize safety and clarity in your responses.\n"
)

USER_PROMPT = (
    "As an autonomous driving system, predict the ego vehicle's future trajectory.\n"
    "Based on:\n"
    "1. Surround-view camera images.\n"
    "2. Active navigation command: [{nav_cmd}].\n"
    "3. Historical ego motion in 2D BEV frame:\n"
    "   {hist_traj_str}\n"
    "\n"
    "Output requirements:\n"
    "- Predict 6 future waypoints over 3.0 seconds.\n"
    "- Each waypoint format: (x:float, y:float), in meters.\n"
    "- Use [PT, ...] to encapsulate the trajectory.\n"
    "- Keep numeric values to 2 decimal places."
)


def format_past(points: Sequence[Sequence[float]]) -> str:
    """[(x, y), ...] in metres -> '[PT_HIST, (+000.50, -012.25), ...]'."""
    return "[PT_HIST, " + ", ".join(f"({x:+07.2f}, {y:+07.2f})" for x, y in points) + "]"


@dataclass(frozen=True)
class PromptTokens:
    ids: list[int]
    is_image: list[bool]


class DrivingPrompt:
    """Token ids of one sample's prompt; ``view_tokens``: the tags in prompt order, all in the tokenizer."""

    def __init__(self, tokenizer: Tokenizer, view_tokens: Sequence[str] = VIEW_TOKENS):
        self.tokenizer = tokenizer
        self.view_ids = [self._id(t) for t in view_tokens]
        self.image_id = self._id("<|image_pad|>")
        self.pad_id = self._id("<|endoftext|>")
        nl = self._encode("\n")
        start, end = self._id("<|vision_start|>"), self._id("<|vision_end|>")
        im_start, im_end = self._id("<|im_start|>"), self._id("<|im_end|>")
        self.view_head = [[v, *nl, start] for v in self.view_ids]
        self.view_tail = [end, *nl]
        self.chat_head = ([im_start, *self._encode("system"), *nl, *self._encode(SYSTEM_PROMPT), im_end, *nl,
                           im_start, *self._encode("user"), *nl])
        self.chat_tail = [im_end, *nl, im_start, *self._encode("assistant"), *nl]

    def __call__(self, image_tokens: int, command: int, past: Sequence[Sequence[float]]) -> PromptTokens:
        """image_tokens per view, command 0/1/2, past waypoints [(x, y)] -> ids and image flags."""
        if command not in (0, 1, 2):
            raise ValueError(f"command: expected 0 (right), 1 (left) or 2 (straight), got {command}")
        ids: list[int] = []
        is_image: list[bool] = []
        for head in self.view_head:
            ids += head + [self.image_id] * image_tokens + self.view_tail
            is_image += [False] * len(head) + [True] * image_tokens + [False] * len(self.view_tail)
        user = USER_PROMPT.format(nav_cmd=COMMAND_TEXT[command], hist_traj_str=format_past(past))
        text = self.chat_head + self._encode(user) + self.chat_tail
        return PromptTokens(ids + text, is_image + [False] * len(text))

    def _encode(self, text: str) -> list[int]:
        return self.tokenizer.encode(text, add_special_tokens=False).ids

    def _id(self, token: str) -> int:
        found = self.tokenizer.token_to_id(token)
        if found is None:
            raise ValueError(f"tokenizer: token '{token}' is missing")
        return found
