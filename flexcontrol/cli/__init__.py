"""The ``flexcontrol`` command line: one module per command group (entry point :func:`flexcontrol.cli.app.main`)."""
