"""Prompt layout (UniDriveVLA's), M-RoPE ids and the demo tokenizer."""

import pytest

from vlga.text.prompt import COMMAND_TEXT, VIEW_TOKENS, DrivingPrompt, format_past
from vlga.text.rope_index import mrope_positions
from vlga.text.tokenizer import _demo_json, demo_tokenizer


def test_text_then_image_then_text_positions():
    # 2 text tokens, one 2x3 image, 2 text tokens.
    pos = mrope_positions([False, False] + [True] * 6 + [False, False], (2, 3))
    assert pos[0].tolist() == [0, 1, 2, 2, 2, 2, 2, 2, 5, 6]
    assert pos[1].tolist() == [0, 1, 2, 2, 2, 3, 3, 3, 5, 6]
    assert pos[2].tolist() == [0, 1, 2, 3, 4, 2, 3, 4, 5, 6]


def test_back_to_back_images_each_restart_their_grid():
    pos = mrope_positions([True] * 8, (2, 2))
    assert pos[0].tolist() == [0, 0, 0, 0, 2, 2, 2, 2]
    assert pos[2].tolist() == [0, 1, 0, 1, 2, 3, 2, 3]


def test_partial_image_run_is_rejected():
    with pytest.raises(ValueError, match="not a whole number"):
        mrope_positions([True] * 5, (2, 2))


def test_prompt_layout_follows_unidrivevla():
    tok = demo_tokenizer()
    prompt = DrivingPrompt(tok)(4, 1, [(1.5, -2.25)] * 4)
    ids = prompt.ids
    nl = tok.encode("\n").ids
    block = [tok.token_to_id(VIEW_TOKENS[0]), *nl, tok.token_to_id("<|vision_start|>")]
    assert ids[:len(block)] == block
    assert ids[len(block):len(block) + 4] == [tok.token_to_id("<|image_pad|>")] * 4
    # The six tags open the six image blocks in order (the system prompt names two of them again).
    tags = [i for i in ids if tok.id_to_token(i) in VIEW_TOKENS]
    assert tags[:6] == [tok.token_to_id(t) for t in VIEW_TOKENS] and len(tags) == 8
    assert sum(prompt.is_image) == 24
    text = tok.decode(ids, skip_special_tokens=False)
    assert f"[{COMMAND_TEXT[1]}]" in text and format_past([(1.5, -2.25)] * 4) in text
    assert text.endswith("<|im_end|>\n<|im_start|>assistant\n")
    assert "<|im_start|>system\n\nGeneralist Autonomous Driving Agent" in text


def test_past_waypoints_are_signed_fixed_width():
    assert format_past([(1.5, -12.345)]) == "[PT_HIST, (+001.50, -012.35)]"


def test_bad_command_is_rejected():
    with pytest.raises(ValueError, match="command: expected 0"):
        DrivingPrompt(demo_tokenizer())(4, 3, [(0.0, 0.0)] * 4)


def test_demo_tokenizer_is_deterministic_and_has_qwen_specials():
    assert _demo_json.__wrapped__() == _demo_json()
    tok = demo_tokenizer()
    specials = ("<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>", "<|image_pad|>")
    for token in (*specials, *VIEW_TOKENS):
        assert tok.token_to_id(token) is not None
        assert tok.encode(token).ids == [tok.token_to_id(token)]
