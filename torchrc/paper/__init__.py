"""The paper's reproduction: ``reproduce`` (training, sweeps, report, figures) and the ablation."""
