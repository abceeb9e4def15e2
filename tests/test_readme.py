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


def test_the_main_job_writes_the_report_when_a_study_fails_and_keeps_its_status(tmp_path):
    """The README's first command, with the installation replaced by a stand-in flexcontrol whose
    'study all' fails: the report is still typeset and the command's exit status is the study's."""
    import stat
    import subprocess

    main_job = (ROOT / "README.md").read_text().split("```bash\n", 1)[1].splitlines()[0]
    job = main_job.split(" && ", 2)[2]  # what follows the venv and the installation
    fake = tmp_path / ".venv" / "bin" / "flexcontrol"
    fake.parent.mkdir(parents=True)
    fake.write_text('#!/bin/sh\n[ "$1" = report ] && { touch report.pdf; exit 0; }\n'
                    '[ "$1 $2" = "study all" ] && exit "$STUDY_STATUS"\nexit 3\n')
    fake.chmod(fake.stat().st_mode | stat.S_IEXEC)
    for status in (1, 0):
        (tmp_path / "report.pdf").unlink(missing_ok=True)
        run = subprocess.run(["bash", "-c", job], cwd=tmp_path, env={"STUDY_STATUS": str(status), "PATH": "/usr/bin:/bin"})
        assert run.returncode == status
        assert (tmp_path / "report.pdf").is_file()
