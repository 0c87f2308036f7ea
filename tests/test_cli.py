"""The command-line layer: verb registration."""


def test_cli_lists_every_verb():
    """Every module of COMMAND_MODULES registers its verbs; a missing one is an error, not a silent skip."""
    import pytest

    from efclab import cli

    help_text = cli.build_parser().format_help()
    verbs = ("convert", "identify", "validate", "sweep", "linear-response", "evaluate", "compare")
    verbs += ("calibrate-track", "ride", "modes", "tune", "grid", "export", "rig", "report", "run")
    for verb in verbs:
        assert verb in help_text, verb
    original = cli.COMMAND_MODULES
    try:
        cli.COMMAND_MODULES = original + ("efclab.not_a_subpackage.commands",)
        with pytest.raises(ModuleNotFoundError):
            cli.build_parser()
    finally:
        cli.COMMAND_MODULES = original
