"""One module per ``scara`` subcommand (the command table is :data:`scara_gym.tuning.cli.COMMANDS`)."""

__all__: list[str] = []
