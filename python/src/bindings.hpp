// The zhskin Python module (docs/python.md): what the binding files share.
//   character.cpp  Character, Clip, Pose, load_character
//   pipeline.cpp   bake, Bake, fit, Model, evaluate, the shipped settings
//   shading.cpp    ShadeEngine, Brdf, lighting, SH and operator helpers
// A thin layer: every call is one or a few calls of the C++ API; zhskin::Error becomes
// zhskin.Error (a RuntimeError) with the same one-line message.
#pragma once

#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstddef>
#include <optional>
#include <string>
#include <vector>


#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/threads.hpp"

// A Pose (std::vector<Transform>) is a Python class of its own, passed by reference, never
// converted to a list (so shading a pose costs no conversion).
PYBIND11_MAKE_OPAQUE(zhskin::Pose)

namespace zhskin::python {

namespace py = pybind11;

// A file name from Python: a str or any os.PathLike (pathlib.Path) that gives a str.
struct FilePath {
  std::string path;
  operator const std::string&() const { return path; }
};

// A fitted or loaded model with what Python shows beside it.
struct Model {
  PoseModel model;
  mutable double file_mb = -1;  // bytes / 1e6 of the file it was loaded from or saved to; < 0: not yet known
  std::optional<py::dict> fit_report;  // fit()'s report (holds Python objects: touched with the GIL only)
  double model_mb() const;  // file_mb, or the bytes save() would write (measured by writing them once)
};

// A read-only NumPy view of data owned by `owner` (kept alive by the array), C order.
template <class T>
py::array readonly_view(py::handle owner, const T* data, std::vector<py::ssize_t> shape) {
  py::array a(py::dtype::of<T>(), std::move(shape), data, owner);
  py::detail::array_proxy(a.ptr())->flags &= ~py::detail::npy_api::NPY_ARRAY_WRITEABLE_;
  return a;
}

// A NumPy array that takes ownership of a vector's buffer (no copy).
template <class T>
py::array adopt(std::vector<T>&& v, std::vector<py::ssize_t> shape) {
  auto* owned = new std::vector<T>(std::move(v));
  py::capsule base(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array(py::dtype::of<T>(), std::move(shape), owned->data(), base);
}

// Blender's forest.exr: the CLI's default environment (eval, shade, render).

void bind_character(py::module_& m);
void bind_pipeline(py::module_& m);
void bind_shading(py::module_& m);

}  // namespace zhskin::python

namespace pybind11::detail {
template <>
struct type_caster<zhskin::python::FilePath> {
  PYBIND11_TYPE_CASTER(zhskin::python::FilePath, const_name("str | os.PathLike"));
  bool load(handle src, bool) {
    object fs = reinterpret_steal<object>(PyOS_FSPath(src.ptr()));
    if (!fs) {
      PyErr_Clear();
      return false;
    }
    if (!PyUnicode_Check(fs.ptr())) return false;  // bytes paths: not taken
    value.path = fs.cast<std::string>();
    return true;
  }
  static handle cast(const zhskin::python::FilePath& p, return_value_policy, handle) {
    return str(p.path).release();
  }
};
}  // namespace pybind11::detail
