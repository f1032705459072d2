"""The ``mjswarm`` command's spellings: one name per option across commands (old names kept as
aliases that say which to use), the scenario given the same way everywhere, and
``mjswarm scenarios``."""

from __future__ import annotations

import argparse
from importlib import resources

import pytest

from mjswarm.cli import build_parser, main
from mjswarm.scenarios import bundled
from mjswarm.sweep import bundled_sweeps


def commands() -> dict[str, argparse.ArgumentParser]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(sub.choices)


def visible_options(p: argparse.ArgumentParser) -> set[str]:
    return {s for a in p._actions if a.help != argparse.SUPPRESS for s in a.option_strings}


def test_one_spelling_per_option_across_commands():
    video = []
    for name, p in commands().items():
        options = visible_options(p)
        assert "--video-workers" not in options and "--scenario" not in options, name
        if "--camera" in options:  # the commands that make a video
            video.append(name)
            assert {"--speed", "--workers"} <= options, name
        dests = {a.dest: a for a in p._actions}
        if "scenario" in dests:  # positional wherever it is taken
            assert not dests["scenario"].option_strings, name
    assert sorted(video) == ["compare", "paper", "run"]
    assert "scenario" in {a.dest for a in commands()["env"]._actions}


@pytest.mark.parametrize("command", [["run"], ["paper"]])
def test_old_video_workers_is_an_alias_that_names_the_new_spelling(command, capsys):
    args = build_parser().parse_args([*command, "--video-workers", "3"])
    assert args.workers == 3
    assert capsys.readouterr().err == "mjswarm: --video-workers is an old spelling; use --workers\n"
    args = build_parser().parse_args([*command, "--workers", "2"])
    assert args.workers == 2 and capsys.readouterr().err == ""


def test_env_takes_the_scenario_positionally_and_the_old_option_with_a_note(capsys):
    parse = build_parser().parse_args
    args = parse(["env", "swarm12", "formation"])
    assert (args.scenario, args.task, args.scenario_option) == ("swarm12", "formation", None)
    args = parse(["env", "formation"])
    assert (args.scenario, args.task) == (None, "formation")  # _cmd_env: the paper scenario
    assert capsys.readouterr().err == ""
    args = parse(["env", "formation", "--scenario", "swarm12"])
    assert (args.scenario, args.scenario_option) == (None, "swarm12")
    err = capsys.readouterr().err
    assert err == (
        "mjswarm: --scenario is an old spelling; use the positional SCENARIO: "
        "mjswarm env SCENARIO TASK\n"
    )
    assert main(["env", "paper", "formation", "--scenario", "swarm12"]) == 2
    assert capsys.readouterr().err.splitlines()[-1] == (
        "mjswarm: error: give the scenario once: mjswarm env SCENARIO TASK (not --scenario too)"
    )


def test_run_video_speed_is_checked_before_the_run(tmp_path, capsys):
    out = tmp_path / "v.mp4"
    assert main(["run", "--video", str(out), "--speed", "0", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert (
        err.startswith("mjswarm: error: speed must be a positive number") and err.count("\n") == 1
    )
    assert not out.exists()


def test_run_video_renders_at_the_given_speed(tmp_path, monkeypatch, capsys):
    from mjswarm.output import video

    seen = {}

    def fake_render(result, path, **kw):
        seen.update(kw, path=path, duration=result.scenario.duration)

    monkeypatch.setattr(video, "render_video", fake_render)
    out = tmp_path / "v.mp4"
    argv = ["run", "--set", "duration=0.05", "--video", str(out), "--speed", "2.5", "--quiet"]
    assert main([*argv, "--workers", "1", "--camera", "follow", "--trail", "3", "--edges"]) == 0
    assert seen == {"speed": 2.5, "camera": "follow", "workers": 1, "progress": seen["progress"],
                    "path": str(out), "duration": 0.05, "trail": 3.0, "edges": True}  # fmt: skip
    assert f"wrote {out}" in capsys.readouterr().err


def first_comment(text: str) -> str:
    return next(line[1:].strip() for line in text.splitlines() if line.startswith("#"))


def test_scenarios_lists_every_bundled_scenario_and_sweep_with_its_description(capsys):
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out.splitlines()
    root = resources.files("mjswarm.scenarios")
    files = {n: root.joinpath(f"{n}.toml") for n in bundled()}
    files |= {n: root.joinpath("sweeps", f"{n}.toml") for n in bundled_sweeps()}
    assert len(files) >= 8 and len(out) == len(files) + 2  # two headings
    assert out[0].startswith("scenarios") and out[len(bundled()) + 1].startswith("sweeps")
    for name, f in files.items():
        description = first_comment(f.read_text())
        assert 20 <= len(description) <= 100, name  # a real one-line description
        assert any(line.split() == [name, *description.split()] for line in out), name


@pytest.mark.parametrize("name", ["paper", "swarm_n"])
def test_scenarios_name_prints_that_file(name, capsys):
    root = resources.files("mjswarm.scenarios")
    f = root.joinpath(f"{name}.toml")
    f = f if f.is_file() else root.joinpath("sweeps", f"{name}.toml")
    assert main(["scenarios", name]) == 0
    assert capsys.readouterr().out == f.read_text()


def test_scenarios_unknown_name_is_one_line_naming_the_bundled_ones(capsys):
    assert main(["scenarios", "nope"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjswarm: error: 'nope' is not a bundled scenario or sweep; bundled: ")
    assert "'paper'" in err and "'swarm_n'" in err and err.count("\n") == 1
