"""One errors module: every torchrc exception lives in torchrc.errors, derives from TorchrcError
and from the builtin it is; every warning derives from TorchrcWarning."""

import importlib
import inspect
import pkgutil

import pytest

import torchrc
import torchrc.errors as E

PUBLIC = [getattr(E, name) for name in E.__all__]
ERRORS = [c for c in PUBLIC if issubclass(c, BaseException) and not issubclass(c, Warning)]
WARNINGS = [c for c in PUBLIC if issubclass(c, Warning)]


@pytest.mark.parametrize("cls", ERRORS, ids=lambda c: c.__name__)
def test_every_error_is_a_torchrc_error_and_a_builtin(cls):
    assert issubclass(cls, E.TorchrcError)
    builtins = [b for b in cls.__mro__ if b.__module__ == "builtins" and b not in (object,)]
    assert cls is E.TorchrcError or any(b is not Exception and b is not BaseException
                                        for b in builtins), cls.__mro__
    assert cls.__doc__


@pytest.mark.parametrize("cls", WARNINGS, ids=lambda c: c.__name__)
def test_every_warning_is_a_torchrc_warning(cls):
    assert issubclass(cls, E.TorchrcWarning) and issubclass(cls, UserWarning) and cls.__doc__


def test_errors_are_reachable_from_the_top_level_and_old_places():
    assert torchrc.errors is E
    from torchrc.models.base import ClampWarning
    from torchrc.robot import KinematicsError, URDFError

    assert ClampWarning is E.ClampWarning and KinematicsError is E.KinematicsError
    assert URDFError is E.URDFError


def test_no_exception_class_is_defined_outside_the_errors_module():
    outside = []
    for info in pkgutil.walk_packages(torchrc.__path__, "torchrc."):
        module = importlib.import_module(info.name)
        for _, obj in inspect.getmembers(module, inspect.isclass):
            if (issubclass(obj, BaseException) and obj.__module__ == info.name
                    and info.name != "torchrc.errors"):
                outside.append(f"{info.name}.{obj.__name__}")
    assert not outside, outside


def test_a_bad_robot_name_is_caught_by_the_base_and_the_builtin():
    with pytest.raises(E.TorchrcError):
        torchrc.load_robot("no-such-robot")
    with pytest.raises(KeyError):
        torchrc.load_robot("no-such-robot")
