"""Progress bars (tqdm) and TensorBoard scalars for the training helpers, both optional.

``Progress(total, desc, enabled, log_dir)``: ``update(n)`` advances the bar, ``scalar(tag, v,
step)`` writes to TensorBoard when ``log_dir`` was given, ``close()`` ends both. ``enabled=None``
shows the bar only for long runs (``total >= LONG``). tqdm and tensorboard are imported only when
used.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["LONG", "Progress"]

#: Steps from which ``progress=None`` shows a bar.
LONG = 20_000


class Progress:
    """A tqdm bar and a TensorBoard ``SummaryWriter``, each only when asked for."""

    def __init__(self, total: int, desc: str, enabled: bool | None = None,
                 log_dir: str | Path | None = None) -> None:  # fmt: skip
        self.bar = self.writer = None
        if enabled is None:
            enabled = total >= LONG
        if enabled:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step", leave=False)
        if log_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(str(log_dir))

    def update(self, n: int) -> None:
        """Advance the bar.

        Parameters
        ----------
        n : int
            Steps done since the last call.
        """
        if self.bar is not None:
            self.bar.update(n)

    def scalar(self, tag: str, value: float, step: int) -> None:
        """Log a TensorBoard scalar (when a ``log_dir`` was given).

        Parameters
        ----------
        tag : str
            Its name.
        value : float
            Its value.
        step : int
            The global step.
        """
        if self.writer is not None:
            self.writer.add_scalar(tag, float(value), step)

    def close(self) -> None:
        """Close the bar and flush and close the writer."""
        if self.bar is not None:
            self.bar.close()
        if self.writer is not None:
            self.writer.flush()
            self.writer.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
