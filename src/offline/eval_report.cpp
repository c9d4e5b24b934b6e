// The eval's outputs: JSON (docs/formats.md "Eval JSON"), a Markdown table, gnuplot figures.
#include <sys/stat.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "zhskin/runtime/error.hpp"
#include "zhskin/offline/eval.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/offline/measures.hpp"

namespace zhskin {
namespace {

using Json = nlohmann::ordered_json;

Json stats_json(const ErrorStats& s) { return Json{{"mean", s.mean}, {"std", s.std}}; }

Json kernels_json(const std::vector<std::optional<ErrorStats>>& v) {
  Json j = Json::object();
  for (std::size_t k = 0; k < 6; ++k)
    j[kEvalKernelNames[k]] = k < v.size() && v[k] ? stats_json(*v[k]) : Json(nullptr);
  return j;
}

std::string cell(const std::optional<ErrorStats>& s) {
  if (!s) return "–";
  char b[64];
  std::snprintf(b, sizeof b, "%.3f ± %.3f", s->mean, s->std);
  return b;
}

}  // namespace

std::string eval_json(const EvalReport& r) {
  Json j;
  j["model_mb"] = r.model_mb;
  j["fit_seconds"] = r.fit_seconds;
  j["holdout"] = r.holdout;
  j["model_kind"] = r.model_kind;
  Json methods = Json::object();
  for (const MethodEval& m : r.methods) {
    Json e;
    e["visibility_error"] = stats_json(m.visibility);
    e["variance_share"] = m.variance_share;
    e["variance_share_total"] = m.variance_share_total;
    e["shading_error"] = Json{{"sh", kernels_json(m.shading_sh)}, {"env", kernels_json(m.shading_env)}};
    methods[m.name] = e;
  }
  j["methods"] = methods;
  j["character"] = r.character;
  j["vertices"] = r.vertices;
  j["training_frames"] = r.training;
  j["heldout_frames"] = r.heldout;
  j["shading_frames"] = r.shading_frames;
  j["ground_truth"] = Json{{"rays", r.rays},
                           {"seconds", r.truth_seconds},
                           {"eye", {r.camera.eye.x(), r.camera.eye.y(), r.camera.eye.z()}},
                           {"target", {r.camera.target.x(), r.camera.target.y(), r.camera.target.z()}}};
  Json noise_sh = Json::object(), noise_env = Json::object();
  for (std::size_t k = 0; k < r.truth_noise_sh.size(); ++k) {
    noise_sh[kEvalKernelNames[k]] = r.truth_noise_sh[k];
    noise_env[kEvalKernelNames[k]] = r.truth_noise_env[k];
  }
  j["ground_truth"]["noise"] = Json{{"sh", noise_sh}, {"env", noise_env}};
  j["refit_seconds"] = r.fit_seconds_of;
  j["seconds"] = r.seconds;
  return j.dump(2) + "\n";
}

std::string eval_table(const EvalReport& r) {
  std::ostringstream o;
  o << "| method | visibility error | variance share | share vs baked SH |";
  for (const char* k : kEvalKernelNames) o << " " << k << " (sh) |";
  for (const char* k : kEvalKernelNames) o << " " << k << " (env) |";
  o << "\n|---|---|---|---|";
  for (int k = 0; k < 12; ++k) o << "---|";
  o << "\n";
  char b[128];
  for (const MethodEval& m : r.methods) {
    std::snprintf(b, sizeof b, "| %s | %.4f ± %.4f | %.3f | %.3f |", m.name.c_str(), m.visibility.mean,
                  m.visibility.std, m.variance_share, m.variance_share_total);
    o << b;
    for (int k = 0; k < 6; ++k) o << " " << cell(k < int(m.shading_sh.size()) ? m.shading_sh[k] : std::nullopt) << " |";
    for (int k = 0; k < 6; ++k)
      o << " " << cell(k < int(m.shading_env.size()) ? m.shading_env[k] : std::nullopt) << " |";
    o << "\n";
  }
  o << "| (ground-truth noise) | | | |";
  for (double x : r.truth_noise_sh) std::snprintf(b, sizeof b, " %.3f |", x), o << b;
  for (double x : r.truth_noise_env) std::snprintf(b, sizeof b, " %.3f |", x), o << b;
  o << "\n";
  return o.str();
}

std::vector<std::string> write_eval_plots(const EvalReport& r, const std::string& dir) {
  if (std::system("command -v gnuplot > /dev/null 2>&1") != 0)
    throw Error("eval --plots: gnuplot is not installed (apt-get install gnuplot-nox); no plots written");
  prepare_output_directory(dir);
  const std::string name = r.character.empty() ? "character" : r.character;
  const std::string d3 = dir + "/fig3_" + name + ".dat", d5 = dir + "/fig5_" + name + ".dat";
  const std::string p3 = dir + "/fig3_" + name + ".png", p5 = dir + "/fig5_" + name + ".png";
  // gnuplot writes by name: into exclusive temporaries, then moved into place as any output.
  const std::string t3 = exclusive_temporary(p3, ".png"), t5 = exclusive_temporary(p5, ".png");
  // Plot data through write_file_atomic: a full disk is reported, not a short .dat.
  auto write_text = [](const std::string& path, const std::string& text) {
    write_file_atomic(path, std::vector<std::uint8_t>(text.begin(), text.end()));
  };
  {
    std::ostringstream f;
    f << "# frame plain cosine convolved heldout\n";
    for (std::size_t i = 0; i < r.fig3_plain.size(); ++i)
      f << i << " " << r.fig3_plain[i] << " " << r.fig3_cos[i] << " " << r.fig3_convolved[i] << " "
        << (r.frame_heldout[i] ? r.fig3_plain[i] : NAN) << "\n";
    write_text(d3, f.str());
  }
  int bars = 0;
  {
    std::ostringstream f;
    f << "# method mean std\n";
    for (const MethodEval& m : r.methods)
      if (m.name == "zh1" || m.name == "paper_linear" || m.name == "model" || m.name == "sh_linear")
        f << m.name << " " << m.visibility.mean << " " << m.visibility.std << "\n", ++bars;
    write_text(d5, f.str());
  }
  std::ostringstream g;
  g << "set terminal pngcairo size 900,500 noenhanced\n"
    << "set output '" << t3 << "'\n"
    << "set title 'Figure 3 (" << name << "): linear fit of plain vs cosine-weighted SH visibility'\n"
    << "set xlabel 'bake frame (points: held out)'\nset ylabel 'visibility error'\nset key top left Left reverse\nset grid\n"
    << "set datafile missing 'nan'\n"
    << "plot '" << d3 << "' using 1:2 with lines lw 2 title 'plain fit vs v',"
    << " '' using 1:3 with lines lw 2 title 'cosine-weighted fit vs v^cos',"
    << " '' using 1:4 with lines lw 2 title 'plain fit convolved (pi M_1 v) vs v^cos',"
    << " '' using 1:5 with points pt 7 ps 0.5 lc rgb 'black' title 'held-out frames'\n"
    << "set output '" << t5 << "'\n"
    << "set title 'Figure 5 (" << name << "): held-out visibility error, mean and std over frames'\n"
    << "set xlabel ''\nset ylabel 'visibility error'\nset style fill solid 0.5\nset boxwidth 0.6\n"
    << "set yrange [0:*]\nset xrange [-0.6:" << bars - 0.4 << "]\nunset key\n"
    << "plot '" << d5 << "' using 0:2:3:xtic(1) with boxerrorbars lc rgb '#4477aa'\n";
  FILE* pipe = popen("gnuplot", "w");
  const std::string script = g.str();
  if (pipe) std::fwrite(script.data(), 1, script.size(), pipe);
  if (!pipe || pclose(pipe) != 0) {
    std::remove(t3.c_str()), std::remove(t5.c_str());
    throw Error(pipe ? "eval --plots: gnuplot failed (script above)" : "eval --plots: cannot start gnuplot");
  }
  for (const auto& [t, p] : {std::pair{t3, p3}, std::pair{t5, p5}}) {
    struct stat st;
    if (::stat(t.c_str(), &st) != 0 || st.st_size == 0) {
      std::remove(t3.c_str()), std::remove(t5.c_str());
      fail(p, "gnuplot did not write the plot");
    }
  }
  try {
    commit_temporary(t3, p3);
  } catch (...) {
    std::remove(t5.c_str());
    throw;
  }
  commit_temporary(t5, p5);
  return {p3, p5};
}

}  // namespace zhskin
