from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_opens_with_two_commands_and_ci_runs_the_test_command():
    text = (ROOT / "README.md").read_text()
    block = text.split("```bash\n", 1)[1].split("```", 1)[0].strip().splitlines()
    assert len(block) == 2
    main_job, tests = block
    assert "flexcontrol study all" in main_job and "flexcontrol report" in main_job
    # CI runs both lines as written, read from this block: the tests first, then the main job
    ci = (ROOT / ".ci" / "run").read_text()
    assert "awk '/^```bash$/" in ci and "sed -n 1p" in ci and "sed -n 2p" in ci
    assert ci.index('bash -c "$test_cmd"') < ci.index('bash -c "$main_job"')
    assert "reports/report.pdf" in main_job or "flexcontrol report" in main_job


def test_readme_closed_loop_example_runs(tmp_path, monkeypatch):
    """The README's script example (design -> exact plant -> metrics -> plot) runs as printed."""
    text = (ROOT / "README.md").read_text()
    code = text.split("## A closed loop in a script", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    monkeypatch.chdir(tmp_path)
    env: dict = {}
    exec(compile(code, "README.md", "exec"), env)
    assert env["tr"].status == "success"
    # the default LQR settles the tip of the exact plant within 1 mm (the rule: within 4 s)
    assert env["m"]["tip_settling_time_s"] <= 4.0
    assert (tmp_path / "lqr.png").stat().st_size > 1000
