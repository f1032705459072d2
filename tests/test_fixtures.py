"""Nothing the redesign did changed a number: `mjswarm run --json` (both fields x both
controllers, both backends), `mjswarm steps --json` and `mjswarm paper`'s tables.json against the
outputs of the commit before it (tests/fixtures/pre_redesign, README there).

The NumPy backend and the step study print byte-identical JSON. The compiled backend became the
C-callback engine, which computes the same equations in scalar loops: its numbers agree within
1e-9 (metres, seconds, newtons) with identical phase times.
"""

import json
from pathlib import Path

import pytest

from mjswarm.cli import main

FIXTURES = Path(__file__).parent / "fixtures" / "pre_redesign"
COMBOS = [(f, c) for f in ("elkilany2020", "merheb2018") for c in ("pid", "smc")]
COMPILED_ATOL = 1e-9


# Keys the summaries gained after the fixtures were made (issue 13's formation metrics of N
# robots): compared elsewhere (tests/test_run.py), dropped here so every older number is checked.
ADDED_KEYS = ("wall_time", "lattice")


def without_wall_time(obj):
    if isinstance(obj, dict):
        return {k: without_wall_time(v) for k, v in obj.items() if k not in ADDED_KEYS}
    if isinstance(obj, list):
        return [without_wall_time(v) for v in obj]
    return obj


def assert_close(got, want, atol, where="$"):
    """Equal structure; numbers within ``atol`` (phase times are compared exactly)."""
    if isinstance(want, dict):
        assert set(got) == set(want), where
        for k in want:
            exact = k in ("gathering_end", "obstacle_start", "obstacle_end", "deployment_start",
                          "deployment_end", "collisions")  # fmt: skip
            assert_close(got[k], want[k], 0.0 if exact else atol, f"{where}.{k}")
    elif isinstance(want, list):
        assert len(got) == len(want), where
        for k, (a, b) in enumerate(zip(got, want, strict=True)):
            assert_close(a, b, atol, f"{where}[{k}]")
    elif isinstance(want, float) and not isinstance(want, bool):
        assert abs(got - want) <= atol, f"{where}: {got!r} != {want!r}"
    else:
        assert got == want, where


def cli_json(capsys, *args):
    assert main([*args]) == 0
    return json.loads(capsys.readouterr().out)


@pytest.mark.parametrize(("field", "controller"), COMBOS)
def test_run_json_numpy_backend_is_byte_identical(capsys, field, controller):
    args = ["run", "--field", field, "--controller", controller, "--json", "--quiet"]
    assert main([*args, "--backend", "numpy"]) == 0
    got = json.loads(capsys.readouterr().out)
    want = json.loads((FIXTURES / f"run_{field}_{controller}_numpy.json").read_text())
    got_text = json.dumps(without_wall_time(got), indent=1)
    assert got_text == json.dumps(without_wall_time(want), indent=1)


@pytest.mark.parametrize(("field", "controller"), COMBOS)
def test_run_json_compiled_backend_agrees(capsys, field, controller):
    got = cli_json(capsys, "run", "--field", field, "--controller", controller, "--json",
                   "--quiet")  # fmt: skip
    want = json.loads((FIXTURES / f"run_{field}_{controller}.json").read_text())
    assert_close(without_wall_time(got), without_wall_time(want), COMPILED_ATOL)


def test_steps_json_is_byte_identical(capsys):
    assert main(["steps", "--json"]) == 0
    assert capsys.readouterr().out == (FIXTURES / "steps.json").read_text()


def test_paper_tables_agree(tmp_path):
    code = main(["paper", "--out", str(tmp_path), "--no-video", "--no-rerun", "--quiet"])
    assert code == 0
    got = json.loads((tmp_path / "tables.json").read_text())
    want = json.loads((FIXTURES / "paper_tables.json").read_text())
    got.pop("versions"), want.pop("versions")  # package versions, not results
    assert_close(without_wall_time(got), without_wall_time(want), COMPILED_ATOL)
