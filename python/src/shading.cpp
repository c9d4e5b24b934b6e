// The runtime from Python: lighting, BRDFs, SH, and the fast CPU shading (zhskin/runtime/shade_fast.hpp).
#include <chrono>
#include <cstring>
#include <memory>
#include <mutex>

#include "bindings.hpp"
#include "zhskin/runtime/brdf.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/sh.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin::python {
namespace {

using RgbVector = std::vector<Eigen::Vector3f>;
static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float));

// The engine keeps a pointer to the model (the Python Model is kept alive beside it) and
// owns workspaces: one call at a time (the lock), with the GIL released while it shades.
struct Engine {
  explicit Engine(const Model& m) : engine(m.model) {}
  ShadeEngine engine;
  std::mutex busy;
};

FastShadeFrame frame_of(const ShLighting& lighting, const Brdf& brdf, const Vec3& eye, bool shadows) {
  return {.lighting = lighting, .eye = eye, .brdf = &brdf, .shadows = shadows};
}

Threading threading(bool parallel) { return parallel ? Threading::parallel : Threading::serial; }

py::array shade(Engine& e, const Pose& pose, const ShLighting& lighting, const Brdf& brdf, const Vec3& eye,
                bool shadows, const std::optional<std::vector<double>>& features, bool parallel) {
  auto rgb = std::make_unique<RgbVector>();
  {
    py::gil_scoped_release nogil;
    std::lock_guard<std::mutex> lock(e.busy);
    const std::span<const double> x = features ? std::span<const double>(*features) : std::span<const double>();
    e.engine.shade(pose, x, frame_of(lighting, brdf, eye, shadows), *rgb, threading(parallel));
  }
  const py::ssize_t n = py::ssize_t(rgb->size());
  const float* data = rgb->empty() ? nullptr : rgb->front().data();
  py::capsule owner(rgb.release(), [](void* p) { delete static_cast<RgbVector*>(p); });
  return py::array(py::dtype::of<float>(), {n, py::ssize_t(3)}, data, owner);
}

py::array shade_crowd(Engine& e, const std::vector<Pose>& poses, const ShLighting& lighting, const Brdf& brdf,
                      const Vec3& eye, bool shadows, bool parallel) {
  std::vector<RgbVector> rgb;
  {
    py::gil_scoped_release nogil;
    std::lock_guard<std::mutex> lock(e.busy);
    e.engine.shade_crowd(poses, {}, frame_of(lighting, brdf, eye, shadows), rgb, threading(parallel));
  }
  const std::size_t n = e.engine.vertex_count();
  py::array_t<float> out({py::ssize_t(rgb.size()), py::ssize_t(n), py::ssize_t(3)});
  float* dst = out.mutable_data();
  for (std::size_t k = 0; k < rgb.size() && n > 0; ++k)
    std::memcpy(dst + k * n * 3, rgb[k].front().data(), n * 3 * sizeof(float));
  return out;
}

// The C++ side of the shading benchmark (tests/python/bench_shade.py): seconds per
// ShadeEngine::shade call, `calls` calls in a row into one reused output, as a C++ program does.
double time_shade(Engine& e, const Pose& pose, const ShLighting& lighting, const Brdf& brdf, const Vec3& eye,
                  int calls) {
  if (calls < 1) throw Error("calls must be >= 1");
  py::gil_scoped_release nogil;
  std::lock_guard<std::mutex> lock(e.busy);
  const FastShadeFrame frame = frame_of(lighting, brdf, eye, true);
  RgbVector rgb;
  e.engine.shade(pose, {}, frame, rgb);  // warm: the workspaces grow once
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < calls; ++i) e.engine.shade(pose, {}, frame, rgb);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() / calls;
}

ShLighting project(const EnvironmentMap& env) { return project_environment(env); }

EnvironmentMap map_from_array(const py::array_t<float, py::array::c_style | py::array::forcecast>& a) {
  if (a.ndim() != 3 || a.shape(2) != 3) throw Error("environment: expected an (H, W, 3) array of linear RGB");
  EnvironmentMap env;
  env.height = int(a.shape(0));
  env.width = int(a.shape(1));
  env.rgb.assign(a.data(), a.data() + a.size());
  return env;
}

py::array sh_eval_array(const py::array_t<double, py::array::c_style | py::array::forcecast>& dirs) {
  const bool one = dirs.ndim() == 1;
  if (!(one && dirs.shape(0) == 3) && !(dirs.ndim() == 2 && dirs.shape(1) == 3))
    throw Error("sh_eval: expected a direction (3,) or directions (N, 3)");
  const py::ssize_t n = one ? 1 : dirs.shape(0);
  py::array_t<double> out(one ? std::vector<py::ssize_t>{kShCoeffs} : std::vector<py::ssize_t>{n, kShCoeffs});
  const double* d = dirs.data();
  double* o = out.mutable_data();
  for (py::ssize_t k = 0; k < n; ++k) {
    const ShVector y = sh_eval(Vec3(d[3 * k], d[3 * k + 1], d[3 * k + 2]));
    std::copy(y.data(), y.data() + kShCoeffs, o + k * kShCoeffs);
  }
  return out;
}

const char* mode_name(BrdfMode m) {
  switch (m) {
    case BrdfMode::kPhong: return "phong";
    case BrdfMode::kDiffuse: return "diffuse";
    case BrdfMode::kTranslucency: return "translucency";
    case BrdfMode::kKernel: return "kernel";
  }
  return "?";
}

}  // namespace

void bind_shading(py::module_& m) {
  py::class_<Brdf>(m, "Brdf",
                   "A shading mode with its 16x16 operator built once (zhskin/runtime/shade_reference.hpp). Brdf('phong:32') "
                   "parses the CLI's --brdf text; ShadeEngine.shade takes either.")
      .def(py::init(&parse_brdf), py::arg("spec"))
      .def_readonly("spec", &Brdf::spec)
      .def_property_readonly("mode", [](const Brdf& b) { return mode_name(b.mode); })
      .def_readonly("alpha", &Brdf::alpha)
      .def_readonly("tau", &Brdf::tau)
      .def_property_readonly("view_dependent", &Brdf::view_dependent)
      .def_property_readonly("operator", [](const Brdf& b) { return b.op.dense(); }, "the dense 16x16 operator M")
      .def("__repr__", [](const Brdf& b) { return "<zhskin.Brdf " + b.spec + ">"; });
  m.def("parse_brdf", &parse_brdf, py::arg("spec"), brdf_syntax());
  m.def("phong_brdf", &phong_brdf, py::arg("alpha"), "normalised Phong about the reflection vector");
  m.def("diffuse_brdf", &diffuse_brdf, "clamped cosine / pi about the normal");
  m.def("translucency_brdf", &translucency_brdf, py::arg("tau") = kDefaultTranslucency,
        "thin-membrane translucency (METHOD.md section 6)");

  m.def("phong_operator", [](double alpha) { return phong_operator(alpha).dense(); }, py::arg("alpha"),
        "M_alpha, the clamped normalised Phong operator, as a dense (16, 16) array");
  m.def("sh_eval", &sh_eval_array, py::arg("dirs"),
        "The 16 real SH (bands 0..3, index l(l+1)+m) at a direction (3,) -> (16,), or directions (N, 3) -> (N, 16); "
        "directions are normalised");

  m.def("load_environment", [](const FilePath& path) {
    EnvironmentMap env;
    {
      py::gil_scoped_release nogil;
      env = load_environment(path);
    }
    const py::ssize_t h = env.height, w = env.width;
    return adopt(std::move(env.rgb), {h, w, 3});
  }, py::arg("path"), "An .exr or .hdr map as an (H, W, 3) float32 array (equirectangular, +Y up)");
  m.def("project_environment", [](const FilePath& path) {
    py::gil_scoped_release nogil;
    return project(load_environment(path));
  }, py::arg("map"), "The (16, 3) RGB SH lighting of an environment map: a path, or an (H, W, 3) array");
  m.def("project_environment", [](const py::array_t<float, py::array::c_style | py::array::forcecast>& a) {
    const EnvironmentMap env = map_from_array(a);
    py::gil_scoped_release nogil;
    return project(env);
  }, py::arg("map"));
  m.def("framing_eye", [](const Character& c, const Vec3& direction) {
    return camera_framing(bounding_box(c.rest_positions), direction.normalized(), Vec3::UnitY()).eye;
  }, py::arg("character"), py::arg("direction") = Vec3(0.2, 0.3, 1.0),
        "An eye framing the rest pose from that direction (zhskin shade's default camera)");

  py::class_<Engine>(m, "ShadeEngine",
                     "The fast CPU shading of a model (SIMD + threads; zhskin/runtime/shade_fast.hpp): build once, "
                     "shade every frame. Keeps the model alive.")
      .def(py::init<const Model&>(), py::arg("model"), py::keep_alive<1, 2>())
      .def_property_readonly("vertex_count", [](const Engine& e) { return e.engine.vertex_count(); })
      .def("shade", &shade, py::arg("pose"), py::arg("lighting"), py::arg("brdf"),
           py::arg("eye") = Vec3(0, 0, 5), py::kw_only(), py::arg("shadows") = true,
           py::arg("features") = py::none(), py::arg("parallel") = true,
           "Every vertex's RGB shade (V, 3) float32 for a pose, (16, 3) SH lighting, a Brdf (or its text) and "
           "a local viewer eye; not clamped. features: step 1's pose features instead of the pose's own.")
      .def("shade", [](Engine& e, const Pose& pose, const ShLighting& lighting, const std::string& brdf, const Vec3& eye,
                       bool shadows, const std::optional<std::vector<double>>& features, bool parallel) {
        return shade(e, pose, lighting, parse_brdf(brdf), eye, shadows, features, parallel);
      }, py::arg("pose"), py::arg("lighting"), py::arg("brdf"), py::arg("eye") = Vec3(0, 0, 5), py::kw_only(),
           py::arg("shadows") = true, py::arg("features") = py::none(), py::arg("parallel") = true)
      .def("shade_crowd", &shade_crowd, py::arg("poses"), py::arg("lighting"), py::arg("brdf"),
           py::arg("eye") = Vec3(0, 0, 5), py::kw_only(), py::arg("shadows") = true, py::arg("parallel") = true,
           "K characters in K poses: (K, V, 3) float32, each equal to shade() of its pose")
      .def("shade_crowd", [](Engine& e, const std::vector<Pose>& poses, const ShLighting& lighting,
                             const std::string& brdf, const Vec3& eye, bool shadows, bool parallel) {
        return shade_crowd(e, poses, lighting, parse_brdf(brdf), eye, shadows, parallel);
      }, py::arg("poses"), py::arg("lighting"), py::arg("brdf"), py::arg("eye") = Vec3(0, 0, 5), py::kw_only(),
           py::arg("shadows") = true, py::arg("parallel") = true)
      .def("_time_shade", &time_shade, py::arg("pose"), py::arg("lighting"), py::arg("brdf"), py::arg("eye"),
           py::arg("calls"), "seconds per C++ ShadeEngine::shade call (benchmark helper)");
}

}  // namespace zhskin::python
