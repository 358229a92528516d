"""b2d-score against the official Bench2Drive tools' own output, for every protocol.

data/b2d_golden was written by data/make_b2d_golden.py: synthetic leaderboard result files (a 70-of-220
evaluation with an unknown status; a full 220-route one resumed over three files, with duplicate records),
and what Thinklab-SJTU/Bench2Drive's merge_route_json.py, ability_benchmark.py and
efficiency_smoothness_benchmark.py printed or wrote for them at the commit of each protocol, run unmodified
with only CARLA stubbed.
"""

import json
import re
from pathlib import Path

import pytest

from vlga.closed_loop import b2d_score

GOLDEN = Path(__file__).parent / "data" / "b2d_golden"
CASES = ("routes70", "routes220_resumed")
#: official ability key -> Tab. 4 column
SKILL_KEYS = {"Merging": "Merging", "Overtaking": "Overtaking", "Emergency_Brake": "Emergency Brake",
              "Give_Way": "Give Way", "Traffic_Signs": "Traffic Sign", "mean": "Mean"}


def _official(case, protocol):
    return json.loads((GOLDEN / case / "official.json").read_text())["protocols"][protocol]


def _pairs(case, protocol, comfort=True):
    """(vlga figure, official figure) for every cell of both tables, as percent / points."""
    official = _official(case, protocol)
    scores = b2d_score.score_results(
        [GOLDEN / case / "results" / name for name in official["file_order"]],
        metric_dir=GOLDEN / "metrics" if comfort else None,
        junction_completion=GOLDEN / "junction_completion.json", protocol=protocol, duplicates="all")
    assert scores.records == official["eval num"]
    assert scores.routes_evaluated == 220 - len(official["ability"]["crashed"])
    return scores, {
        "Driving Score": (scores.tab3["Driving Score"], official["driving score"]),
        "Success Rate (%)": (scores.tab3["Success Rate (%)"], 100 * official["success rate"]),
        "Efficiency": (scores.tab3["Efficiency"], official["Driving Efficiency"]),
        **({"Comfortness": (scores.tab3["Comfortness"], 100 * official["Driving Smoothness"])} if comfort else {}),
        **{column: (scores.tab4[column], 100 * official["ability"][key]) for key, column in SKILL_KEYS.items()},
    }


@pytest.mark.parametrize("protocol", tuple(b2d_score.PROTOCOLS))
@pytest.mark.parametrize("case", CASES)
def test_every_figure_equals_the_official_tools(case, protocol):
    # Comfortness (the slow one) once per case: no protocol changes it, nor did the official script.
    _, pairs = _pairs(case, protocol, comfort=protocol == "0.0.4")
    for column, (ours, theirs) in pairs.items():
        assert ours == pytest.approx(theirs, rel=1e-12, abs=1e-12), column
        assert f"{ours:.2f}" == f"{theirs:.2f}", column


def test_protocols_differ_on_the_golden_evaluations():
    # Guard that the goldens exercise the rules that tell the protocols apart.
    for case in CASES:
        skills = {p: _official(case, p)["ability"] for p in b2d_score.PROTOCOLS}
        assert skills["0.0.4"]["Traffic_Signs"] != skills["0.0.3"]["Traffic_Signs"]
        assert skills["0.0.3"]["Merging"] != skills["pre-0.0.3"]["Merging"]


def test_printed_cells_equal_the_official_two_decimals(capsys):
    official = _official("routes70", "0.0.4")
    args = [str(GOLDEN / "routes70" / "results" / name) for name in official["file_order"]]
    assert b2d_score.main([*args, "--metric-dir", str(GOLDEN / "metrics"),
                           "--junction-completion", str(GOLDEN / "junction_completion.json")]) == 0
    captured = capsys.readouterr()
    rows = [[c.strip() for c in line.split("|")][1:] for line in captured.out.splitlines()
            if line.startswith("VLGA")]
    _, pairs = _pairs("routes70", "0.0.4")
    printed = dict(zip(b2d_score.TAB3_COLUMNS + b2d_score.TAB4_COLUMNS, rows[0] + rows[1], strict=True))
    assert {c: printed[c] for c in pairs} == {c: f"{theirs:.2f}" for c, (_, theirs) in pairs.items()}
    assert re.fullmatch(r"vlga b2d-score: warning: route \d+ \(.*eval\.json\): unknown status 'Started', "
                        r"counted as failed\n", captured.err)
