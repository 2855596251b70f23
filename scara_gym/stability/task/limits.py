"""The task certificate's defaults that the CLI's parser shows in its help: a leaf without imports, so that
building ``scara stability``'s parser does not load the certificate (numba, the kernels)."""

DEFAULT_MAX_LEAVES = 512
"""Leaf cells :func:`~scara_gym.stability.task.certify.certify_task` encloses at most per cell: a joint-1 move with
joint 2 free over [0, 1] kg and offsets of +-0.5 deg needs a few hundred (payload ranges of 0.0625 kg, offsets down
to 0.125 deg), the move of both joints 8; the time limit is the budget that binds."""

__all__ = ["DEFAULT_MAX_LEAVES"]
