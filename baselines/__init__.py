"""Baseline models compared with the reservoir (installed as ``torchrc.baselines``)."""
