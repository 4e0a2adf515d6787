"""Evaluation: eq. (6), the generalization sweeps of the paper and their named summaries."""

from torchrc.robot.metrics import tool_tip_distances, tool_tip_error

__all__ = ["tool_tip_distances", "tool_tip_error"]
