"""The workbench (``scara_gym.tuning``): the ``scara`` CLI, Optuna studies, reports and SB3 agents."""

__all__: list[str] = []
