"""The data-side prompt processor: per-sample prompts batched, padded and positioned as the expert expects."""

import pickle

import pytest
import torch

from vlga.text.processor import PromptProcessor
from vlga.text.prompt import VIEW_TOKENS, DrivingPrompt
from vlga.text.rope_index import mrope_positions
from vlga.text.tokenizer import demo_tokenizer


@pytest.fixture(scope="module")
def processor():
    """Shows ``ego_past_traj`` as given, so rows' pasts are the prompts' (the UniDriveVLA layout: below)."""
    return PromptProcessor(demo_tokenizer(), VIEW_TOKENS, factor=32, history_layout="batch")


def raw(commands, pasts, hw=(64, 96)):
    return {"images": torch.zeros(len(commands), 6, 3, *hw, dtype=torch.uint8),
            "command": torch.tensor(commands), "ego_past_traj": torch.tensor(pasts, dtype=torch.float32)}


def test_each_row_is_that_samples_prompt_right_padded(processor):
    trained = [[0.5 * i - 3.0, 2.5 * i - 9.75] for i in range(4)]  # in the demo corpus: a shorter prompt
    odd = [[13.37, -42.42]] * 4
    out = processor(raw([1, 2], [trained, odd]))
    prompt = DrivingPrompt(demo_tokenizer(), VIEW_TOKENS)
    expected = [prompt(2 * 3, 1, trained), prompt(2 * 3, 2, odd)]
    lengths = [len(p.ids) for p in expected]
    assert lengths[0] < lengths[1] and out["input_ids"].shape == (2, lengths[1])
    for i, p in enumerate(expected):
        n = lengths[i]
        assert out["input_ids"][i, :n].tolist() == p.ids
        assert out["visual_mask"][i, :n].tolist() == p.is_image and not out["visual_mask"][i, n:].any()
        assert out["attention_mask"][i, :n].all() and not out["attention_mask"][i, n:].any()
        assert (out["input_ids"][i, n:] == prompt.pad_id).all()
        assert torch.equal(out["position_ids"][i, :, :n], mrope_positions(p.is_image, (2, 3)))
    assert out["images"] is not None and out["command"].tolist() == [1, 2]  # the batch passes through


def test_the_command_reaches_the_text_after_the_images_only(processor):
    past = [[0.0, -2.0]] * 4
    a, b = processor(raw([0], [past])), processor(raw([1], [past]))
    end = int(a["visual_mask"][0].nonzero().max()) + 1
    assert torch.equal(a["input_ids"][0, :end], b["input_ids"][0, :end])
    tok = demo_tokenizer()
    assert "TURN RIGHT" in tok.decode(a["input_ids"][0, end:].tolist())
    assert "TURN LEFT" in tok.decode(b["input_ids"][0, end:].tolist())


def test_image_tokens_follow_the_image_size(processor):
    out = processor(raw([2], [[[0.0, 0.0]] * 4], hw=(96, 192)))
    assert out["visual_mask"].sum() == 6 * (3 * 6)
    with pytest.raises(ValueError, match="64x90 is not a multiple of 32"):
        processor(raw([2], [[[0.0, 0.0]] * 4], hw=(64, 90)))


def test_survives_pickling_for_loader_workers(processor):
    batch = raw([0, 2], [[[1.0, 2.0]] * 4] * 2)
    again = pickle.loads(pickle.dumps(processor))
    assert torch.equal(again(batch)["input_ids"], processor(batch)["input_ids"])


def test_by_default_the_prompt_shows_unidrivevlas_past_from_minus_1_5_to_0_s():
    past = [[0.1, -8.0], [0.2, -6.0], [0.3, -4.0], [0.4, -2.0]]  # -2.0 ... -0.5 s, all valid
    out = PromptProcessor(demo_tokenizer(), VIEW_TOKENS, factor=32)(raw([2], [past]))
    text = demo_tokenizer().decode(out["input_ids"][0].tolist())
    assert "[PT_HIST, (+000.20, -006.00), (+000.30, -004.00), (+000.40, -002.00), (+000.00, +000.00)]" in text
    with pytest.raises(ValueError, match="history_layout: expected one of unidrivevla, batch, got 'vlga'"):
        PromptProcessor(demo_tokenizer(), VIEW_TOKENS, factor=32, history_layout="vlga")
