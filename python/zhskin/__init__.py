"""zhskin from Python: bake, fit, shade and evaluate skinned characters (docs/python.md).

A thin layer over the C++ library (pybind11): every function calls the C++ API, arrays come
in and out as NumPy arrays (read-only views of the C++ data where the layout allows), and
every zhskin error is raised as zhskin.Error (a RuntimeError) with zhskin's one-line message.
"""
import numpy as _numpy  # noqa: F401 (the extension needs NumPy: a missing one fails here, by name)

from ._zhskin import *  # noqa: F401,F403
from ._zhskin import Error, __version__  # noqa: F401

from . import _zhskin

for _name in dir(_zhskin):  # zhskin.Error, zhskin.Bake, ... in tracebacks and help()
    _item = getattr(_zhskin, _name)
    if isinstance(_item, type) and getattr(_item, "__module__", "") == "zhskin._zhskin":
        _item.__module__ = "zhskin"
del _name, _item
