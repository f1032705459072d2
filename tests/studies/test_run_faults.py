"""``mjswarm run`` in an imperfect world with failures (issue 25): the summary, read back from
``--json`` and the text, names the failed robots by mode and the working robots' formation."""

import json

from mjswarm import cli


def test_run_reports_failed_and_working_robots(capsys):
    args = ["run", "paper", "--quiet", "--set", "duration=25", "--set", "faults.fraction=0.34",
            "--set", "faults.at=10", "--set", 'faults.modes=["vanish"]', "--set",
            "sensing.position_noise=0.05"]  # fmt: skip
    assert cli.main([*args, "--json"]) == 0
    rob = json.loads(capsys.readouterr().out)["robustness"]
    assert rob["failed"] == {"stop": 0, "vanish": 1, "stuck_sensor": 0, "wander": 0}
    assert rob["working"]["robots"] == 2
    assert rob["working"]["components"] in (1, 2)
    assert cli.main(args) == 0
    text = capsys.readouterr().out
    assert "failed robots: vanish 1; working 2 in" in text
