// import zhskin (docs/python.md): the extension module zhskin._zhskin, re-exported by the
// package's __init__.py.
#include "bindings.hpp"
#include "zhskin/runtime/error.hpp"

PYBIND11_MODULE(_zhskin, m) {
  namespace py = pybind11;
  m.doc() = "zhskin: shadowed relighting of skinned characters with 1D BRDFs (docs/python.md)";
  m.attr("__version__") = ZHSKIN_VERSION;
  // Every zhskin::Error arrives as zhskin.Error (a RuntimeError) with its one-line message.
  py::register_exception<zhskin::Error>(m, "Error", PyExc_RuntimeError);
  zhskin::python::bind_character(m);
  zhskin::python::bind_shading(m);
  zhskin::python::bind_pipeline(m);
}
