"""Training helpers for reservoir computing: offline fit, online training, saving, export.

    net = torchrc.Reservoir(1, 1, 500, readout_inputs=True, dtype=torch.float64)
    readout = torchrc.rc.fit(net, u, y, washout=500)          # ridge on [u, x], installed
    y_hat = torchrc.rc.predict(net, u_test)

Files: ``checks`` (series and washout checks), ``progress`` (tqdm bar, TensorBoard scalars),
``fit`` (offline: state collection, one washout, readout fit), ``online`` + ``online_kernel``
(per-sample online training in native code).
"""

from torchrc.rc.fit import collect, fit, predict
from torchrc.rc.online import OnlineTrainer

__all__ = ["OnlineTrainer", "collect", "fit", "predict"]
