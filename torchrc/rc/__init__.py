"""Training helpers for reservoir computing: offline fit, online training, saving, export.

    net = torchrc.Reservoir(1, 1, 500, readout_inputs=True, dtype=torch.float64)
    readout = torchrc.rc.fit(net, u, y, washout=500)          # ridge on [u, x], installed
    y_hat = torchrc.rc.predict(net, u_test)

Files: ``checks`` (series and washout checks), ``progress`` (tqdm bar, TensorBoard scalars),
``fit`` (offline: state collection, one washout, readout fit), ``online`` + ``online_kernel``
(per-sample online training in native code), ``saving`` (one file, ``weights_only=True``),
``export`` (TorchScript / torch.export / ONNX of a trained step).
"""

from torchrc.rc.export import ESNStep, export_esn_step
from torchrc.rc.fit import collect, fit, predict
from torchrc.rc.online import OnlineTrainer
from torchrc.rc.saving import load, save

__all__ = ["ESNStep", "OnlineTrainer", "collect", "export_esn_step", "fit", "load", "predict",
           "save"]
