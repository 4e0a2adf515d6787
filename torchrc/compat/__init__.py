"""The one place torchrc reads or overrides private state of the frameworks it builds on.

* ``torchrc.compat.torch`` -- PyTorch: a tensor's version counter, an optimizer's step hooks,
  a scheduler's step counter, and the ``nn.Module`` hooks (``_apply``, ``_load_from_state_dict``)
  that let a module's non-parameter state follow ``.to()`` and old state dicts load.
* ``torchrc.compat.lightning`` -- Lightning: whether a trainer is attached, the manual
  optimisation step counter, and the random draw Lightning's fit loop makes before any hook.

Each module states the framework versions it was checked against (``SUPPORTED``, the range of
``pyproject.toml``); ``tests/test_compat.py`` fails when the installed version leaves the range or
one of the private names moves. Nothing is imported here eagerly (``import torchrc`` stays light).
"""
