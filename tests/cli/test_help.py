"""Every command's --help: boolean options are flags, listed without a value type."""

import pytest
import typer

from flexcontrol.cli.app import app, main


def _commands():
    main(["--help"])  # registers the command modules
    root = typer.main.get_command(app)

    def walk(cmd, path):
        yield path, cmd
        for name, sub in sorted(getattr(cmd, "commands", {}).items()):
            yield from walk(sub, path + [name])

    return list(walk(root, []))


COMMANDS = _commands()


def _is_bool(param) -> bool:
    annotation = getattr(getattr(param, "type_descriptor", None), "annotation", None)
    return annotation is bool or getattr(getattr(param, "type", None), "name", None) == "boolean"


def test_the_commands_are_all_there():
    paths = {" ".join(p) for p, _ in COMMANDS}
    assert {"", "simulate", "plan", "design", "animate", "study run", "study all", "export fmu"} <= paths


@pytest.mark.parametrize("path,cmd", COMMANDS, ids=[" ".join(p) or "flexcontrol" for p, _ in COMMANDS])
def test_help_lists_boolean_options_as_flags(path, cmd, capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")  # nothing elided
    flags = [p for p in cmd.params if p.param_type_name == "option" and _is_bool(p)]
    assert all(p.is_flag for p in flags), [p.opts for p in flags if not p.is_flag]
    assert main(path + ["--help"]) == 0
    out = capsys.readouterr().out
    assert "Usage" in out and "--help" in out
    assert "<bool>" not in out and "BOOLEAN" not in out, out
    for p in flags:
        assert p.opts[0] in out


def test_main_registers_its_commands_once_per_process():
    from flexcontrol.cli.app import app

    for _ in range(3):
        assert main(["--version"]) == 0
    names = [c.name or c.callback.__name__ for c in app.registered_commands]
    assert len(names) == len(set(names))
    assert len(app.registered_groups) == len({g.name for g in app.registered_groups})
