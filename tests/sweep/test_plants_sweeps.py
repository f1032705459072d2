"""The bundled sweeps behind docs/plants/report.md load and expand into the report's cells."""

import itertools

from mjswarm.sweep.spec import load_sweep

PLANTS = ("point_mass", "diff_drive")
FIELDS = ("elkilany2020", "merheb2018")
CONTROLLERS = ("pid", "smc")


def cells(sweep, keys):
    return cells_of(sweep.runs(), keys)


def cells_of(runs, keys):
    return [tuple(r.params[k] for k in keys) for r in runs]


def test_plants_paper_is_both_plants_fields_and_controllers_from_the_papers_start():
    s = load_sweep("plants_paper")
    keys = ("plant.kind", "field.kind", "controller.kind")
    assert s.base == "paper" and s.draws == 1
    assert sorted(cells(s, keys)) == sorted(itertools.product(PLANTS, FIELDS, CONTROLLERS))
    assert all("robots.initial" not in r.overrides for r in s.runs())  # the paper's own start


def test_plants_random_pairs_the_eight_cells_on_paper_randoms_first_three_draws():
    s = load_sweep("plants_random")
    runs = s.runs()
    assert len(runs) == 24 and s.draws == 3
    keys = ("plant.kind", "field.kind", "controller.kind")
    for draw in range(3):
        same = [r for r in runs if r.draw == draw]
        assert sorted(cells_of(same, keys)) == sorted(itertools.product(PLANTS, FIELDS,
                                                                        CONTROLLERS))  # fmt: skip
        assert len({str(r.params["robots.initial"]) for r in same}) == 1  # one start per draw
    # paper_random's draws: the same master seed and key give the same starts
    reference = [r.params["robots.initial"] for r in load_sweep("paper_random").runs()]
    for draw in range(3):
        start = next(r.params["robots.initial"] for r in runs if r.draw == draw)
        assert start == reference[2 * draw]  # paper_random: PID and SMC of a draw adjacent


def test_plants_epuck_is_the_epuck_and_a_point_mass_of_its_limits():
    s = load_sweep("plants_epuck")
    assert s.base == "paper_epuck"
    assert sorted(cells(s, ("plant.kind", "controller.kind"))) == sorted(
        itertools.product(("point_mass", "epuck"), CONTROLLERS))  # fmt: skip
    assert s.fixed == {"plant.mass": 0.4, "plant.radius": 0.035, "plant.max_force": 1.5,
                       "plant.max_speed": 0.129}  # fmt: skip


def test_the_dry_run_lists_every_cell(capsys):
    from mjswarm.cli import main

    assert main(["sweep", "plants_random", "--dry-run", "--sample", "24"]) in (0, None)
    out = capsys.readouterr().out
    assert "24 runs = 8 axis combinations x 3 draws x 1 repeat" in out
    for plant, field, controller in itertools.product(PLANTS, FIELDS, CONTROLLERS):
        line = f"plant.kind={plant} field.kind={field} controller.kind={controller}"
        assert out.count(line) == 3
    assert "valid: 24 of 24 runs" in out
