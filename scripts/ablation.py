"""Ablation of the reservoir's generalization (see ``torchrc.paper.ablation``).

    python scripts/ablation.py [--seeds 5] [--out runs/ablation] [--variants a,b,...]
"""

from torchrc.paper.ablation import main

if __name__ == "__main__":
    main()
