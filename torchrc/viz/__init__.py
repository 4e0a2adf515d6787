"""See the robots: a 3-D browser viewer (viser) and animations (matplotlib + imageio).

``torchrc view`` / ``torchrc.viz.app.Viewer`` and ``torchrc animate`` /
``torchrc.viz.animate.animate``. Needs the ``viz`` extra (``pip install 'torchrc[viz]'``);
nothing here imports viser, yourdfpy or imageio before a function needs them.
"""
