// The offline pipeline from Python: bake (zhskin/offline/bake.hpp), fit (fit.hpp), the model
// (model.hpp), evaluate (eval.hpp). The long calls release the GIL; their progress bars are
// drawn only with progress=True.
#include <unistd.h>

#include <filesystem>

#include "bindings.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/offline/eval_lighting.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/offline/measures.hpp"
#include "zhskin/offline/pipeline.hpp"
#include "zhskin/offline/holdout.hpp"
#include "zhskin/runtime/lighting.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin::python {

double Model::model_mb() const {
  // The bytes save() would write, counted by writing them once to /dev/null (written through,
  // zhskin/runtime/output_file.hpp): no file in a shared directory.
  if (file_mb < 0) file_mb = double(save_model("/dev/null", model)) / 1e6;
  return file_mb;
}

namespace {

void warn(const std::string& message) {
  if (!message.empty() && PyErr_WarnEx(PyExc_UserWarning, message.c_str(), 1) != 0) throw py::error_already_set();
}

template <class T>
py::array_t<T> array_of(const std::vector<T>& v) {
  return py::array_t<T>(py::ssize_t(v.size()), v.data());
}

// ---- bake ------------------------------------------------------------------------------

py::dict bake_settings_dict(const BakeSettings& s) {
  py::dict d;
  d["animations"] = s.animations;
  d["frames"] = s.frames;
  d["rays"] = s.rays;
  d["augment"] = s.augment.spec();
  d["augment_rays"] = s.augment_rays;
  d["holdout"] = s.holdout;
  d["seed"] = s.seed;
  d["offset"] = s.offset_fraction;
  return d;
}

// The shipped settings (zhskin bake's defaults) with the fields given overridden.
BakeSettings bake_settings(const std::optional<std::vector<std::string>>& animations, std::optional<int> frames,
                           std::optional<int> rays, const std::optional<std::string>& augment,
                           std::optional<int> augment_rays, const std::optional<std::string>& holdout,
                           std::optional<std::uint64_t> seed, std::optional<double> offset) {
  BakeSettings s = shipped_bake_settings();
  if (animations) s.animations = *animations;
  if (frames) s.frames = *frames;
  if (rays) s.rays = *rays;
  if (augment) s.augment = parse_bake_augment(*augment);
  if (augment_rays) s.augment_rays = *augment_rays;
  if (holdout) s.holdout = *holdout;
  if (seed) s.seed = *seed;
  if (offset) s.offset_fraction = *offset;
  return s;
}

Bake run_bake(const Character& c, const BakeSettings& s, int threads, bool progress) {
  BakeResult result;
  bool interrupted = false;
  {
    py::gil_scoped_release nogil;
    ThreadLimit limit(threads);
    BakeRun run;
    run.progress = progress;
    run.on_frame = [&](std::size_t, std::size_t) {  // Ctrl-C (a notebook's interrupt) stops after the frame
      py::gil_scoped_acquire gil;
      interrupted = PyErr_CheckSignals() != 0;
      return !interrupted;
    };
    result = bake_visibility(c, s, run);
  }
  if (interrupted) throw py::error_already_set();
  warn(result.warning);
  return std::move(result.bake);
}

// ---- fit -------------------------------------------------------------------------------

std::string storage_name(CoefficientStorage s) { return coefficient_storage_name(s); }

py::dict fit_settings_dict(const FitSettings& s) {
  py::dict d;
  d["model"] = model_kind_name(s.model);
  d["targets"] = model_target_name(s.target);
  d["features"] = s.features ? py::object(py::str(feature_encoding_name(*s.features))) : py::object(py::none());
  d["storage"] = storage_name(s.storage);
  d["holdout"] = py::none();  // the bake's own
  d["lobes"] = s.lobes;
  d["synthetic"] = s.synthetic_poses;
  d["joints"] = joint_subsets_name(s.subsets);
  d["basis"] = s.basis;
  d["code"] = s.code == PoseCode::Kind::kernel ? "kernel" : "mlp";
  d["hidden"] = s.mlp.hidden;
  d["steps"] = s.mlp.steps;
  d["batch"] = s.mlp.batch;
  d["learning_rate"] = s.mlp.learning_rate;
  d["seed"] = s.mlp.seed;
  return d;
}

py::dict fit_report_dict(const FitReport& r, const HeldOutFigures& h) {
  py::dict d;
  d["heldout_error"] = h.error.mean;  // as zhskin fit prints them
  d["variance_share"] = h.variance_share_total;
  d["trained_frames"] = array_of(r.trained);
  d["heldout_frames"] = array_of(r.holdout.heldout);
  d["lobe_seconds"] = r.lobe_seconds;
  d["model_seconds"] = r.model_seconds;
  d["ridge_relative"] = r.ridge_relative;
  d["mean_features_per_vertex"] = r.mean_features_per_vertex;
  d["basis_captured"] = r.basis_captured;
  d["code_error"] = r.code_error;
  d["basis_seconds"] = r.basis_seconds;
  d["code_seconds"] = r.code_seconds;
  d["warning"] = r.warning;
  return d;
}

// zhskin fit's steps (zhskin/offline/pipeline.hpp: fit_bake), on a bake in memory.
Model run_fit(const Bake& bake, FitSettings s, int threads, bool progress) {
  FitResult fit;
  Model out;
  {
    py::gil_scoped_release nogil;
    ThreadLimit limit(threads);
    s.progress = progress;
    fit = fit_bake(bake, s);
  }
  warn(fit.report.warning);
  out.fit_report = fit_report_dict(fit.report, fit.held_out);
  out.model = std::move(fit.model);
  return out;
}

// ---- evaluate --------------------------------------------------------------------------

py::dict run_evaluate(const Model& model, const Bake& bake, const std::optional<FilePath>& env_path, int rays,
                      int frames, int threads, bool progress, const std::vector<FilePath>& modes, int mode_lights) {
  if (frames < 1) throw Error("evaluate: frames must be >= 1");
  EvalResult result;
  {
    py::gil_scoped_release nogil;
    ThreadLimit limit(threads);
    const EnvironmentMap env = load_environment(env_path ? env_path->path : std::string(kDefaultEnvironmentMap));  // fails first: cheap
    EvalSettings s;
    s.rays = rays;
    s.shading_frames = frames;
    s.progress = progress;
    ShadingModesSettings ms;  // as zhskin eval --modes: the shading modes sh, lights, hybrid per map
    for (const FilePath& f : modes) ms.maps.push_back(f.path);
    ms.lights.lights = mode_lights;
    result = evaluate_model(model.model, model.model_mb(), bake, env, s, ms);  // zhskin/offline/pipeline.hpp
  }
  const EvalReport& rep = result.report;
  py::dict d = py::module_::import("json").attr("loads")(result.json);
  // Beyond the CLI's JSON: the per-frame errors behind its means.
  py::dict per_frame;
  for (const MethodEval& me : rep.methods) per_frame[py::str(me.name)] = me.frame_visibility_error;
  d["frame_visibility_error"] = per_frame;
  py::dict fig3;
  fig3["plain"] = rep.fig3_plain;
  fig3["cos"] = rep.fig3_cos;
  fig3["convolved"] = rep.fig3_convolved;
  fig3["heldout"] = rep.frame_heldout;
  d["fig3"] = fig3;
  return d;
}

py::object pose_kinds(const Bake& b) {
  py::list kinds;
  for (const BakeFrame& f : b.frames) kinds.append(bake_pose_kind_name(f.kind));
  return kinds;
}

}  // namespace

void bind_pipeline(py::module_& m) {
  py::class_<Bake>(m, "Bake",
                   "Baked SH visibility over a character's frames (zhskin/offline/bake.hpp). Arrays are read-only views "
                   "of the bake's own memory.")
      .def_static("load", [](const FilePath& path) {
        py::gil_scoped_release nogil;
        return load_bake(path);
      }, py::arg("path"))
      .def("save", [](const Bake& b, const FilePath& path) {
        py::gil_scoped_release nogil;
        save_bake(path, b);
      }, py::arg("path"), "Writes the bake file (.zhbake), as zhskin bake does")
      .def_property_readonly("character", [](const Bake& b) -> const Character& { return b.character; },
                             py::return_value_policy::reference_internal)
      .def_property_readonly("frame_count", &Bake::frame_count)
      .def_property_readonly("vertex_count", &Bake::vertex_count)
      .def_property_readonly("features", [](py::object self) {
        const Bake& b = self.cast<const Bake&>();
        return readonly_view(self, b.features.data(),
                             {py::ssize_t(b.frame_count()), py::ssize_t(b.feature_spec.size())});
      }, "(F, J) float64 pose features per frame (the last column the constant 1)")
      .def_property_readonly("visibility", [](py::object self) {
        const Bake& b = self.cast<const Bake&>();
        return readonly_view(self, b.visibility.data(),
                             {py::ssize_t(b.frame_count()), py::ssize_t(b.vertex_count()), kShCoeffs});
      }, "(F, V, 16) float32 unweighted SH visibility in each vertex's frame")
      .def_property_readonly("visibility_cos", [](py::object self) {
        const Bake& b = self.cast<const Bake&>();
        return readonly_view(self, b.visibility_cos.data(),
                             {py::ssize_t(b.cos_frame_count()), py::ssize_t(b.vertex_count()), kShCoeffs});
      }, "(F_cos, V, 16) float32 cosine-weighted SH visibility of the leading (clip) frames")
      .def_property_readonly("feature_joints", [](const Bake& b) { return b.feature_spec.joints; })
      .def_property_readonly("feature_encoding",
                             [](const Bake& b) { return feature_encoding_name(b.feature_spec.encoding); })
      .def_property_readonly("animations", [](const Bake& b) { return b.settings.animations; })
      .def_property_readonly("frame_kinds", &pose_kinds, "per frame: clip, shuffle, box, perturb, blend, mix")
      .def_property_readonly("frame_animations", [](const Bake& b) {
        std::vector<std::uint32_t> v;
        for (const BakeFrame& f : b.frames) v.push_back(f.animation);
        return array_of(v);
      }, "per frame: the index into animations")
      .def_property_readonly("frame_times", [](const Bake& b) {
        std::vector<double> v;
        for (const BakeFrame& f : b.frames) v.push_back(f.time);
        return array_of(v);
      }, "per frame: the clip time in seconds (0 for a synthetic pose)")
      .def_property_readonly("settings", [](const Bake& b) { return bake_settings_dict(b.settings); })
      .def("pose", [](const Bake& b, std::size_t f) {
        if (f >= b.frame_count()) throw py::index_error("frame " + std::to_string(f) + " of " + std::to_string(b.frame_count()));
        return b.pose(f);
      }, py::arg("frame"))
      .def("holdout", [](const Bake& b, const std::optional<std::string>& spec) {
        const Holdout h = make_holdout(b, spec.value_or(b.settings.holdout.empty() ? kDefaultHoldout : b.settings.holdout));
        py::dict d;
        d["spec"] = h.spec.str();
        d["training"] = array_of(h.training);
        d["heldout"] = array_of(h.heldout);
        return d;
      }, py::arg("spec") = py::none(), "The frames a hold-out spec trains on and holds out (default: the bake's)")
      .def("__repr__", [](const Bake& b) {
        return "<zhskin.Bake of '" + b.character.name + "': " + std::to_string(b.frame_count()) + " frames x " +
               std::to_string(b.vertex_count()) + " vertices>";
      });
  m.def("load_bake", [](const FilePath& path) {
    py::gil_scoped_release nogil;
    return load_bake(path);
  }, py::arg("path"));

  m.def("bake", [](const Character& c, const std::optional<std::vector<std::string>>& animations,
                   std::optional<int> frames, std::optional<int> rays, const std::optional<std::string>& augment,
                   std::optional<int> augment_rays, const std::optional<std::string>& holdout,
                   std::optional<std::uint64_t> seed, std::optional<double> offset, int threads, bool progress) {
    return run_bake(c, bake_settings(animations, frames, rays, augment, augment_rays, holdout, seed, offset), threads,
                    progress);
  }, py::arg("character"), py::kw_only(), py::arg("animations") = py::none(), py::arg("frames") = py::none(),
        py::arg("rays") = py::none(), py::arg("augment") = py::none(), py::arg("augment_rays") = py::none(),
        py::arg("holdout") = py::none(), py::arg("seed") = py::none(), py::arg("offset") = py::none(),
        py::arg("threads") = 0, py::arg("progress") = false,
        "Ray-casts SH visibility (zhskin bake): shipped_bake_settings() with the fields given overridden. "
        "augment='none' bakes the clip frames alone. Releases the GIL; Ctrl-C stops it after a frame.");
  m.def("shipped_bake_settings", [] { return bake_settings_dict(shipped_bake_settings()); },
        "zhskin bake's defaults, as bake()'s keyword arguments");

  py::class_<Model>(m, "Model", "A fitted pose model (zhskin/runtime/model.hpp): linear or pose code, lobes or SH targets.")
      .def_static("load", [](const FilePath& path) {
        py::gil_scoped_release nogil;
        Model out;
        out.model = load_model(path);
        out.file_mb = double(model_file_bytes(path)) / 1e6;
        return out;
      }, py::arg("path"))
      .def("save", [](Model& mo, const FilePath& path) {
        py::gil_scoped_release nogil;
        mo.file_mb = double(save_model(path, mo.model)) / 1e6;
      }, py::arg("path"), "Writes the model file (.zhmodel), as zhskin fit does")
      .def_property_readonly("model_mb", &Model::model_mb, "the model file's bytes / 1e6")
      .def_property_readonly("kind", [](const Model& mo) { return mo.model.kind_name(); }, "linear or pose-code")
      .def_property_readonly("target", [](const Model& mo) { return model_target_name(mo.model.target); }, "lobes or sh")
      .def_property_readonly("lobes", [](const Model& mo) { return mo.model.lobes; })
      .def_property_readonly("storage", [](const Model& mo) { return storage_name(mo.model.storage); })
      .def_property_readonly("feature_encoding",
                             [](const Model& mo) { return feature_encoding_name(mo.model.feature_spec.encoding); })
      .def_property_readonly("vertex_count", [](const Model& mo) { return mo.model.vertex_count(); })
      .def_property_readonly("feature_count", [](const Model& mo) { return mo.model.feature_count(); })
      .def_property_readonly("params_per_vertex", [](const Model& mo) { return mo.model.params_per_vertex; })
      .def_property_readonly("holdout", [](const Model& mo) { return mo.model.holdout; })
      .def_property_readonly("heldout_frames", [](const Model& mo) { return array_of(mo.model.heldout_frames); })
      .def_property_readonly("training_frames", [](const Model& mo) { return array_of(mo.model.training_frames); })
      .def_property_readonly("fit_seconds", [](const Model& mo) { return mo.model.fit_seconds; })
      .def_property_readonly("character", [](const Model& mo) -> const Character& { return mo.model.character; },
                             py::return_value_policy::reference_internal)
      .def_property_readonly("coefficients", [](py::object self) {
        const PoseModel& pm = self.cast<const Model&>().model;
        const py::ssize_t d = pm.params_per_vertex;
        return readonly_view(self, pm.coefficients.data(), {py::ssize_t(pm.coefficients.size()) / d, d});
      }, "(rows, d) float32: step 1's coefficient rows, CSR over vertices (exact halves for f16 storage)")
      .def_property_readonly("fit_report", [](const Model& mo) -> py::object {
        return mo.fit_report ? py::object(*mo.fit_report) : py::object(py::none());
      }, "fit()'s report (None for a loaded model)")
      .def("features", [](const Model& mo, const Pose& pose) {
        return array_of(pose_features(mo.model.character, mo.model.feature_spec, pose));
      }, py::arg("pose"), "The model's pose features of a pose")
      .def("synthesize_sh", [](const Model& mo, const std::vector<double>& features) {
        std::vector<float> sh;
        mo.model.synthesize_sh(features, sh);
        return adopt(std::move(sh), {py::ssize_t(mo.model.vertex_count()), kShCoeffs});
      }, py::arg("features"), "Step 1: every vertex's SH visibility (V, 16) for pose features (or a Pose)")
      .def("synthesize_sh", [](const Model& mo, const Pose& pose) {
        std::vector<float> sh;
        mo.model.synthesize_sh(pose_features(mo.model.character, mo.model.feature_spec, pose), sh);
        return adopt(std::move(sh), {py::ssize_t(mo.model.vertex_count()), kShCoeffs});
      }, py::arg("pose"))
      .def("predict_sh", [](const Model& mo, const Bake& bake, const std::vector<std::uint32_t>& frames) {
        for (std::uint32_t f : frames)
          if (f >= bake.frame_count()) throw py::index_error("frame " + std::to_string(f) + " of " + std::to_string(bake.frame_count()));
        std::vector<float> sh;
        {
          py::gil_scoped_release nogil;
          sh = model_sh(mo.model, bake, frames);
        }
        return adopt(std::move(sh), {py::ssize_t(frames.size()), py::ssize_t(bake.vertex_count()), kShCoeffs});
      }, py::arg("bake"), py::arg("frames"), "The SH visibility (n, V, 16) the model predicts at bake frames")
      .def("__repr__", [](const Model& mo) {
        return "<zhskin.Model " + std::string(mo.model.kind_name()) + ", " + model_target_name(mo.model.target) + " of '" +
               mo.model.character.name + "'>";
      });
  m.def("load_model", [](const FilePath& path) {
    py::gil_scoped_release nogil;
    Model out;
    out.model = load_model(path);
    out.file_mb = double(model_file_bytes(path)) / 1e6;
    return out;
  }, py::arg("path"));

  m.def("fit", [](const Bake& bake, const std::string& model, const std::optional<std::string>& targets,
                  std::optional<int> basis, std::optional<int> steps, const std::optional<std::vector<int>>& hidden,
                  const std::optional<std::string>& features, const std::optional<std::string>& storage,
                  const std::optional<std::string>& holdout, std::optional<int> lobes,
                  const std::optional<std::string>& code, std::optional<bool> synthetic,
                  const std::optional<std::string>& joints, std::optional<std::uint64_t> seed,
                  std::optional<int> batch, std::optional<double> learning_rate, int threads, bool progress) {
    FitOptions o;
    o.model = model;
    o.targets = targets, o.features = features, o.storage = storage, o.holdout = holdout, o.code = code;
    o.joints = joints, o.basis = basis, o.steps = steps, o.lobes = lobes, o.batch = batch, o.hidden = hidden;
    o.synthetic = synthetic, o.seed = seed, o.learning_rate = learning_rate;
    return run_fit(bake, fit_settings_from(o), threads, progress);
  }, py::arg("bake"), py::kw_only(), py::arg("model") = "pose-code", py::arg("targets") = py::none(),
        py::arg("basis") = py::none(), py::arg("steps") = py::none(), py::arg("hidden") = py::none(),
        py::arg("features") = py::none(), py::arg("storage") = py::none(), py::arg("holdout") = py::none(),
        py::arg("lobes") = py::none(), py::arg("code") = py::none(), py::arg("synthetic") = py::none(),
        py::arg("joints") = py::none(), py::arg("seed") = py::none(), py::arg("batch") = py::none(),
        py::arg("learning_rate") = py::none(), py::arg("threads") = 0, py::arg("progress") = false,
        "Fits the pose model (zhskin fit): model='pose-code' starts from shipped_fit_settings(), 'linear' from "
        "paper_fit_settings(); the fields given override. holdout None: the bake's own. Releases the GIL.");
  m.def("shipped_fit_settings", [] { return fit_settings_dict(shipped_fit_settings()); },
        "fit()'s defaults (zhskin fit's), as its keyword arguments");
  m.def("paper_fit_settings", [] { return fit_settings_dict(paper_fit_settings()); },
        "fit(model='linear')'s defaults: the paper's global linear 2-lobe model on the clip frames");

  m.def("evaluate", &run_evaluate, py::arg("model"), py::arg("bake"), py::kw_only(), py::arg("env") = py::none(),
        py::arg("rays") = 256, py::arg("frames") = 6, py::arg("threads") = 0, py::arg("progress") = false,
        py::arg("modes") = std::vector<FilePath>{}, py::arg("mode_lights") = 1,
        "zhskin eval: every method against the bake and ray-traced ground truth at up to `frames` held-out frames, "
        "`rays` per vertex and kernel, under env (default forest.exr); with `modes` (a list of maps) also the "
        "shading modes sh, lights, hybrid on each (eval --modes, `mode_lights` lights per map; default: none). "
        "Returns the eval JSON as a dict, plus "
        "frame_visibility_error (per method, per held-out frame) and fig3. Releases the GIL.");
}

}  // namespace zhskin::python
