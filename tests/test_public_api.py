"""The package's public face (python-control's docstrings test, stumpy's private kernels).

- ``import hybridauv`` gives the few entry points a user needs, each documented, and loads
  no numerical library by itself (the CLI sets its threading before numpy is imported);
- every name a module lists in ``__all__`` exists and every public function or class there
  is documented;
- no raw Numba kernel is public anywhere (a kernel reads out of bounds on wrong shapes; its
  checked door refuses them): kernels carry a ``_`` prefix, and every module with public
  names lists them in ``__all__``.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
import subprocess
import sys

import pytest
from numba.core.registry import CPUDispatcher

import hybridauv

#: Contract kernels reached through a registry only: a law's ``step`` and ``trim_memory``, a
#: form's ``forces``.
CONTRACT_KERNELS = {"step", "trim_memory", "forces"}
MODULES = sorted(m.name for m in pkgutil.walk_packages(hybridauv.__path__, "hybridauv."))


def test_the_package_exposes_its_entry_points_lazily():
    for name in hybridauv.__all__:
        value = getattr(hybridauv, name)
        if name != "__version__":
            assert inspect.getdoc(value), name
    out = subprocess.run([sys.executable, "-c", "import sys, hybridauv; print('numpy' in sys.modules)"],
                         capture_output=True, text=True, check=True).stdout.strip()
    assert out == "False"
    with pytest.raises(AttributeError):
        hybridauv.no_such_name  # noqa: B018


@pytest.mark.parametrize("module_name", MODULES)
def test_every_listed_public_name_exists_and_is_documented(module_name):
    module = importlib.import_module(module_name)
    listed = getattr(module, "__all__", None)
    if listed is None:
        return
    assert len(set(listed)) == len(listed), f"{module_name}.__all__ lists a name twice"
    for name in listed:
        assert hasattr(module, name), f"{module_name}.__all__ lists {name!r}, which does not exist"
        value = getattr(module, name)
        assert not isinstance(value, CPUDispatcher), f"{module_name}.{name} is a raw kernel in __all__"
        if inspect.isfunction(value) or inspect.isclass(value):
            assert inspect.getdoc(value), f"{module_name}.{name} has no docstring"


@pytest.mark.parametrize("module_name", MODULES)
def test_raw_kernels_are_private_and_modules_list_their_public_names(module_name):
    module = importlib.import_module(module_name)
    public_kernels = [name for name, value in vars(module).items()
                      if isinstance(value, CPUDispatcher) and not name.startswith("_")
                      and getattr(value, "__module__", module_name) == module_name
                      and name not in CONTRACT_KERNELS]
    assert not public_kernels, f"{module_name}: raw kernels with public names {public_kernels}"
    own = [name for name, value in vars(module).items() if not name.startswith("_")
           and (inspect.isfunction(value) or inspect.isclass(value))
           and getattr(value, "__module__", None) == module_name]
    if own:
        assert hasattr(module, "__all__"), f"{module_name} defines public names {own} but no __all__"
