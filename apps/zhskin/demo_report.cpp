// The demo's report page (demo_report.hpp). Plain HTML and CSS, no scripts from elsewhere:
// the page's one inline script only records, for tests, how many images failed to load.
#include "demo_report.hpp"

#include <cstdio>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <sstream>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/io.hpp"

namespace zhskin::cli {
namespace {

using Json = nlohmann::ordered_json;  // keeps the files' key order (methods in table order)

std::string escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

std::string base64(const std::vector<std::uint8_t>& bytes) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  for (std::size_t i = 0; i < bytes.size(); i += 3) {
    const std::uint32_t b0 = bytes[i], b1 = i + 1 < bytes.size() ? bytes[i + 1] : 0,
                        b2 = i + 2 < bytes.size() ? bytes[i + 2] : 0;
    const std::uint32_t v = (b0 << 16) | (b1 << 8) | b2;
    out += k[(v >> 18) & 63];
    out += k[(v >> 12) & 63];
    out += i + 1 < bytes.size() ? k[(v >> 6) & 63] : '=';
    out += i + 2 < bytes.size() ? k[v & 63] : '=';
  }
  return out;
}

std::string data_uri(const std::string& path, const char* mime) {
  return std::string("data:") + mime + ";base64," + base64(read_file(path));
}

std::string fmt(const char* f, double v) {
  char b[64];
  std::snprintf(b, sizeof b, f, v);
  return b;
}

Json read_json(const std::string& path) {
  try {
    const auto bytes = read_file(path);
    return Json::parse(bytes.begin(), bytes.end());
  } catch (const nlohmann::json::exception& e) {
    fail(path, std::string("not valid JSON: ") + e.what());
  }
}

void images(std::ostringstream& h, const std::vector<DemoReport::Image>& list, const char* cls) {
  for (const auto& im : list) {
    if (!std::filesystem::exists(im.path)) {
      h << "<p class=missing>missing picture: " << escape(im.path) << "</p>\n";
      continue;
    }
    h << "<figure class=" << cls << "><img alt=\"" << escape(im.caption) << "\" src=\"" << data_uri(im.path, "image/png")
      << "\"><figcaption>" << escape(im.caption) << "</figcaption></figure>\n";
  }
}

// "0.100 ± 0.011" from {"mean", "std"}, "–" for null / absent.
std::string mean_std(const Json& j) {
  if (!j.is_object() || !j.contains("mean") || !j["mean"].is_number()) return "–";
  return fmt("%.3f", j["mean"].get<double>()) + " ± " + fmt("%.3f", j.value("std", 0.0));
}

void error_table(std::ostringstream& h, const Json& e) {
  const std::vector<std::pair<std::string, std::string>> cols = {
      {"sh", "phong_1"}, {"sh", "phong_8"}, {"sh", "phong_32"}, {"sh", "phong_128"}, {"sh", "translucency"},
      {"env", "phong_1"}, {"env", "phong_32"}};
  h << "<table><tr><th>method</th><th>visibility error</th><th>variance share</th>";
  for (const auto& [light, kernel] : cols) h << "<th>" << kernel << " (" << light << ")</th>";
  h << "</tr>\n";
  if (!e.contains("methods") || !e["methods"].is_object()) return;
  for (const auto& [name, m] : e["methods"].items()) {
    h << "<tr" << (name == "model" ? " class=ours" : "") << "><td>" << escape(name) << "</td><td>"
      << mean_std(m.value("visibility_error", Json())) << "</td><td>"
      << (m.contains("variance_share") && m["variance_share"].is_number() ? fmt("%.3f", m["variance_share"].get<double>())
                                                                          : "–")
      << "</td>";
    for (const auto& [light, kernel] : cols) {
      Json cell;
      if (m.contains("shading_error") && m["shading_error"].contains(light) && m["shading_error"][light].contains(kernel))
        cell = m["shading_error"][light][kernel];
      h << "<td>" << mean_std(cell) << "</td>";
    }
    h << "</tr>\n";
  }
  h << "</table>\n";
}

const Json* find_case(const Json& b, const std::string& name, const std::string& path,
                                int threads) {
  if (!b.contains("cases")) return nullptr;
  for (const auto& c : b["cases"])
    if (c.value("name", "") == name && c.value("path", "") == path && (threads == 0 || c.value("threads", 0) == threads))
      return &c;
  return nullptr;
}

void timing_table(std::ostringstream& h, const DemoReport& r, const Json& b) {
  h << "<table><tr><th>what</th><th>zhskin (this machine)</th><th>paper (2008)</th></tr>\n";
  auto row = [&](const std::string& what, const std::string& ours, const std::string& paper) {
    h << "<tr><td>" << escape(what) << "</td><td>" << escape(ours) << "</td><td>" << escape(paper) << "</td></tr>\n";
  };
  if (r.bake_seconds >= 0)
    row("bake (training data)", fmt("%.1f s", r.bake_seconds) + fmt(", %.1f M rays/s", r.bake_mrays_per_second),
        "1-10 hours per animation");
  if (r.fit_seconds >= 0) row("fit", fmt("%.1f s", r.fit_seconds), "< 5 minutes");
  if (r.model_mb >= 0) row("model size", fmt("%.2f MB", r.model_mb), "4.6-11.2 MB (Feng et al.: 76-430 MB)");
  const int all = b.contains("machine") ? b["machine"].value("threads", 0) : 0;
  for (const char* path : {"cpu", "gpu"}) {
    if (const auto* c = find_case(b, "character", path, std::string(path) == "cpu" ? all : 0))
      row(std::string("shading, one character, ") + path + (std::string(path) == "cpu" ? fmt(", %.0f threads", all) : ""),
          fmt("%.0f frames/s", c->value("fps", 0.0)) + fmt(" (%.0fx faster than ray tracing each frame)",
                                                           c->value("speedup_vs_raytrace", 0.0)),
          "> 170 Hz (2008 GPU)");
    if (const auto* c = find_case(b, "crowd_256", path, std::string(path) == "cpu" ? all : 0))
      row(std::string("shading, crowd of 256 characters, ") + path,
          fmt("%.1f frames/s", c->value("fps", 0.0)) + fmt(" = %.0f character-frames/s", 256 * c->value("fps", 0.0)), "");
  }
  if (b.contains("raytrace_frame_ms"))
    row("ray-traced visibility per frame (Embree, 256 rays/vertex)", fmt("%.1f ms", b["raytrace_frame_ms"].get<double>()),
        "");
  if (b.contains("machine"))
    row("machine", fmt("%.0f threads", all) + fmt(", STREAM triad %.1f GB/s", b["machine"].value("stream_gbps", 0.0)) +
                       fmt(", FMA %.0f GFLOP/s", b["machine"].value("fma_gflops", 0.0)),
        "");
  h << "</table>\n";
}

}  // namespace

void write_demo_report(const std::string& path, const DemoReport& r) {
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8><title>zhskin demo: " << escape(r.character)
    << "</title>\n<style>body{font-family:sans-serif;max-width:1400px;margin:auto;padding:1em;color:#222}"
       "img{max-width:100%}figure{margin:1em 0}figure.half{display:inline-block;width:48%;vertical-align:top}"
       "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #bbb;padding:3px 6px;text-align:right}"
       "td:first-child,th:first-child{text-align:left}tr.ours{background:#eef6ee}.missing{color:#b00}"
       "figcaption{font-size:90%;color:#555}</style></head>\n<body>\n";
  h << "<h1>zhskin demo</h1>\n<p>Self-shadowed relighting of <b>" << escape(r.character) << "</b> under <b>"
    << escape(r.env)
    << "</b>: visibility baked by ray casting, fitted by zonal-harmonic lobes driven by a linear pose model, and "
       "shaded for poses the fit never saw, against ray-traced ground truth (Nowrouzezahrai et al., EG 2008).</p>\n";
  h << "<h2>Unshadowed | zhskin | ray-traced ground truth</h2>\n";
  if (r.comparisons.empty()) h << "<p>No comparison images (zhskin was built without OpenGL).</p>\n";
  images(h, r.comparisons, "half");
  if (!r.animation.empty() && std::filesystem::exists(r.animation))
    h << "<h2>Animation</h2>\n<video controls loop muted autoplay src=\"" << data_uri(r.animation, "video/mp4")
      << "\"></video>\n";
  h << "<h2>Errors on held-out frames</h2>\n";
  if (!r.eval_json.empty()) {
    const Json e = read_json(r.eval_json);
    h << "<p>Hold-out <code>" << escape(e.value("holdout", "")) << "</code>, " << e.value("vertices", 0)
      << " vertices. Visibility error: Σ‖v̂ − v‖² / Σ‖v‖² per frame; variance share: pose-dependent variance left "
         "(1 = no better than the training mean); shading: relative RMS error against ray-traced ground truth, "
         "lit by the SH projection (sh) or the full map (env). <code>model</code> is the model shipped; <code>paper_linear</code> the paper's linear 2-lobe model fitted on the same frames.</p>\n";
    error_table(h, e);
  }
  images(h, r.figures, "half");
  h << "<h2>Speed and size against the paper</h2>\n";
  Json b = r.bench_json.empty() ? Json::object() : read_json(r.bench_json);
  timing_table(h, r, b);
  h << "<h2>Settings and stages</h2>\n<table>";
  for (const auto& [k, v] : r.settings) h << "<tr><td>" << escape(k) << "</td><td>" << escape(v) << "</td></tr>";
  for (const auto& s : r.stages) h << "<tr><td>stage: " << escape(s.name) << "</td><td>" << escape(s.status) << "</td></tr>";
  h << "</table>\n";
  // For tests (headless Chromium --dump-dom): how many images did not decode.
  h << "<script>window.addEventListener('load',function(){var n=0,t=0;for(const i of document.images){t++;"
       "if(!i.complete||i.naturalWidth==0)n++;}document.body.setAttribute('data-images',t);"
       "document.body.setAttribute('data-broken-images',n);});</script>\n</body></html>\n";
  const std::string text = h.str();
  write_file_atomic(path, std::vector<std::uint8_t>(text.begin(), text.end()));
}

}  // namespace zhskin::cli
