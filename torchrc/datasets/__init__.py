"""Standard reservoir-computing benchmark series, generated exactly as defined.

    x = torchrc.datasets.mackey_glass(10_000, tau=17)          # (n,) float64 numpy array
    u, y = torchrc.datasets.narma(4000, order=10, seed=0)      # (n, 1), (n, 1)
    x_in, y_out = torchrc.datasets.to_forecasting(x, horizon=1)

Files: ``mackey_glass`` (delay differential equation, RK4 with the delayed term interpolated),
``narma`` (NARMA-n, Atiya & Parlos 2000), ``chaotic`` (Lorenz, Rössler: RK4; Hénon map),
``mso`` (multiple superimposed oscillator), ``windows`` (forecasting pairs, splits).
"""

from torchrc.datasets.chaotic import henon, lorenz, rossler
from torchrc.datasets.mackey_glass import mackey_glass
from torchrc.datasets.mso import mso
from torchrc.datasets.narma import narma
from torchrc.datasets.windows import to_forecasting

__all__ = ["henon", "lorenz", "mackey_glass", "mso", "narma", "rossler", "to_forecasting"]
