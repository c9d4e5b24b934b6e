// zhskin bench MODEL [--json FILE] [--paths cpu,gpu]: frames per second of the fast CPU shading
// (shade_fast.hpp) and, where an OpenGL 4.5 device is present, of the GPU compute path
// (gpu_shade.hpp, docs/gpu.md) for one character and crowds, beside a STREAM-like triad and an
// FMA-throughput loop measured in the same run, and against ray tracing each frame's visibility
// with Embree (docs/runtime.md, docs/formats.md "Bench JSON"). The machine measurements are in
// bench_machine.cpp, the GPU cases in bench_gpu.cpp (bench_support.hpp).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <nlohmann/json.hpp>
#include <random>
#include <string>
#include <tuple>
#include <vector>

#include <tbb/info.h>

#include "bench_lit.hpp"
#include "bench_support.hpp"
#include "command.hpp"
#include "stages.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/isa.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/runtime/threads.hpp"

namespace zhskin::cli {
namespace {

using namespace bench;

// Frames of K characters (new poses, light rotation, view and α each frame) for >= seconds.
CaseResult run_case(ShadeEngine& engine, Scenario& sc, std::size_t K, int threads, double seconds, bool shadows) {
  const ThreadLimit gc(threads);
  std::vector<Eigen::Vector3f> rgb;
  std::vector<std::vector<Eigen::Vector3f>> crowd;
  return time_frames(sc, K, seconds, shadows, Clock::now(), [&](const std::vector<Pose>& poses, const FastShadeFrame& frame) {
    if (K == 1) engine.shade(poses[0], {}, frame, rgb);
    else engine.shade_crowd(poses, {}, frame, crowd);
  });
}

// One frame ray traced: skin, BVH build, 512 directions over the sphere (256 traced), shading.
double raytrace_frame_seconds(const PoseModel& model, Scenario& sc) {
  const Character& c = model.character;
  Skinner skinner(c);
  SkinnedMesh mesh;
  RayScene scene;
  std::vector<float> vis(c.vertex_count() * 16);
  double best = 1e300;
  for (int rep = 0; rep < 3; ++rep) {
    const Pose pose = sc.random_pose();
    const auto t0 = Clock::now();
    skinner.skin_pose(pose, mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, c.triangles);
    bake_pose(mesh, scene, 512, float(1e-4 * bounding_box(c.rest_positions).diagonal()), 1, vis.data(), nullptr);
    best = std::min(best, seconds_since(t0));
  }
  return best;
}


// Without MODEL: the default character baked and fitted as zhskin ships them (and the paper's
// linear model, the baseline) into out/bench-cache/, reused when they are already there.
std::pair<std::string, std::string> cached_default_models() {
  const std::string dir = "out/bench-cache", bake = dir + "/BCN_Epileptic.zhbake", model = dir + "/BCN_Epileptic.zhmodel",
                    paper = dir + "/BCN_Epileptic.paper_linear.zhmodel";
  std::error_code ec;
  if (std::filesystem::exists(model, ec) && std::filesystem::exists(paper, ec)) {
    std::printf("bench: using the cached default model %s (baseline %s)\n", model.c_str(), paper.c_str());
    return {model, paper};
  }
  std::filesystem::create_directories(dir, ec);
  if (ec) fail(dir, "cannot create the bench cache: " + ec.message());
  std::printf("bench: no MODEL given; baking and fitting the default character into %s (once)\n", dir.c_str());
  if (!std::filesystem::exists(bake, ec))
    run_bake("/usr/share/assimp/models/X/BCN_Epileptic.X", shipped_bake_settings(), 0, false, bake, false);
  run_fit(bake, shipped_fit_settings(), 0, model, false);
  run_fit(bake, paper_fit_settings(), 0, paper, false);
  return {model, paper};
}

// The model and the baseline measured alternately, three rounds of seconds/3 each, the median
// round of each: both see the same machine load.
std::pair<CaseResult, CaseResult> run_side_by_side(ShadeEngine& a, Scenario& sa, ShadeEngine& b, Scenario& sb,
                                                   std::size_t K, int threads, double seconds) {
  std::vector<CaseResult> ra, rb;
  for (int round = 0; round < 3; ++round) {
    ra.push_back(run_case(a, sa, K, threads, seconds / 3, true));
    rb.push_back(run_case(b, sb, K, threads, seconds / 3, true));
  }
  auto median = [](std::vector<CaseResult> v) {
    std::sort(v.begin(), v.end(), [](const CaseResult& x, const CaseResult& y) { return x.fps < y.fps; });
    return v[1];
  };
  return {median(ra), median(rb)};
}


// The roofline of a bench JSON as SVG: per case (CPU) its arithmetic intensity (flops / bytes per
// frame) against its achieved GFLOP/s, under the roofs min(FMA, STREAM × intensity) of the same run
// for each thread count and ISA measured.
void write_roofline_svg(const nlohmann::json& j, const std::string& path) {
  struct Point {
    double x, y;
    std::string label, colour;
    bool baseline;
  };
  std::vector<Point> points;
  std::vector<std::tuple<double, double, std::string>> roofs;  // gbps, gflops, label
  const auto colour_of = [](const std::string& isa) {
    return isa == "avx512" ? std::string("#c0392b") : isa == "avx2" ? std::string("#2471a3") : std::string("#7d7d7d");
  };
  for (const auto& c : j.at("cases")) {
    if (c.value("path", "") != "cpu" || !c.contains("roof_gbps")) continue;
    const std::string isa = c.value("isa", "avx2"), t = std::to_string(c["threads"].get<int>());
    const std::string label = c["name"].get<std::string>() + " " + t + "t " + isa;
    points.push_back({c["flops_per_frame"].get<double>() / c["bytes_per_frame"].get<double>(),
                      c["achieved_gflops"].get<double>(), label, colour_of(isa), false});
    if (c.contains("baseline_fps"))
      points.push_back({c["baseline_flops_per_frame"].get<double>() / c["baseline_bytes_per_frame"].get<double>(),
                        c["baseline_fps"].get<double>() * c["baseline_flops_per_frame"].get<double>() / 1e9,
                        label + " (baseline)", colour_of(isa), true});
    const std::tuple<double, double, std::string> roof{c["roof_gbps"].get<double>(), c["roof_gflops"].get<double>(),
                                                       t + " thread" + (t == "1" ? "" : "s") + ", " + isa};
    if (std::find(roofs.begin(), roofs.end(), roof) == roofs.end()) roofs.push_back(roof);
  }
  if (points.empty()) fail(path, "roofline: the bench JSON has no CPU cases with bounds");
  double x0 = 1e300, x1 = 0, y0 = 1e300, y1 = 0;
  for (const Point& p : points) x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  for (const auto& [bw, fl, l] : roofs) x0 = std::min(x0, fl / bw), x1 = std::max(x1, fl / bw), y1 = std::max(y1, fl);
  x0 = std::pow(10, std::floor(std::log10(x0)) - 0.3), x1 = std::pow(10, std::ceil(std::log10(x1)) + 0.3);
  y0 = std::pow(10, std::floor(std::log10(y0))), y1 = std::pow(10, std::ceil(std::log10(y1)));
  const double W = 860, H = 540, L = 70, R = 300, T = 40, B = 60;
  const auto X = [&](double x) { return L + (W - L - R) * std::log10(x / x0) / std::log10(x1 / x0); };
  const auto Y = [&](double y) { return H - B - (H - T - B) * std::log10(y / y0) / std::log10(y1 / y0); };
  std::string svg;
  char buf[512];
  const auto add = [&](const char* fmt, auto... args) {
    std::snprintf(buf, sizeof buf, fmt, args...);
    svg += buf;
  };
  add("<svg xmlns='http://www.w3.org/2000/svg' width='%.0f' height='%.0f' font-family='sans-serif' font-size='11'>\n", W, H);
  add("<rect width='100%%' height='100%%' fill='white'/>\n");
  add("<text x='%.0f' y='22' font-size='14'>Roofline: %s %s model, %s (STREAM %.1f GB/s, FMA %.1f GFLOP/s, same run)</text>\n",
      L, j.value("kind", "").c_str(), j.value("target", "").c_str(), j.value("storage", "").c_str(),
      j["machine"].value("stream_gbps", 0.0), j["machine"].value("fma_gflops", 0.0));
  for (double d = x0; d <= x1 * 1.0001; d *= 10) {
    add("<line x1='%.1f' y1='%.0f' x2='%.1f' y2='%.0f' stroke='#ddd'/>\n", X(d), T, X(d), H - B);
    add("<text x='%.1f' y='%.0f' text-anchor='middle'>%g</text>\n", X(d), H - B + 16, d);
  }
  for (double d = y0; d <= y1 * 1.0001; d *= 10) {
    add("<line x1='%.0f' y1='%.1f' x2='%.0f' y2='%.1f' stroke='#ddd'/>\n", L, Y(d), W - R, Y(d));
    add("<text x='%.0f' y='%.1f' text-anchor='end'>%g</text>\n", L - 6, Y(d) + 4, d);
  }
  add("<text x='%.0f' y='%.0f' text-anchor='middle'>arithmetic intensity (flop / byte per frame)</text>\n", (L + W - R) / 2,
      H - 18);
  add("<text x='16' y='%.0f' transform='rotate(-90 16 %.0f)' text-anchor='middle'>GFLOP/s</text>\n", (T + H - B) / 2,
      (T + H - B) / 2);
  double ly = T + 10;
  for (const auto& [bw, fl, label] : roofs) {
    const double ridge = fl / bw;
    const bool dashed = label.rfind("1 thread,", 0) == 0;
    add("<polyline fill='none' stroke='#333' stroke-width='1.5' %s points='%.1f,%.1f %.1f,%.1f %.1f,%.1f'/>\n",
        dashed ? "stroke-dasharray='5,4'" : "", X(x0), Y(std::max(y0, bw * x0)), X(ridge), Y(fl), X(x1), Y(fl));
    add("<text x='%.1f' y='%.1f'>%s: %.0f GFLOP/s</text>\n", X(x1) - 150, Y(fl) - 4, label.c_str(), fl);
  }
  for (const Point& p : points) {
    if (p.baseline)
      add("<rect x='%.1f' y='%.1f' width='8' height='8' fill='none' stroke='%s' stroke-width='1.5'/>\n", X(p.x) - 4,
          Y(p.y) - 4, p.colour.c_str());
    else add("<circle cx='%.1f' cy='%.1f' r='4.5' fill='%s'/>\n", X(p.x), Y(p.y), p.colour.c_str());
    add("<text x='%.0f' y='%.0f' fill='%s'>%s: %.1f GFLOP/s</text>\n", W - R + 12, ly, p.colour.c_str(), p.label.c_str(), p.y);
    add("<line x1='%.1f' y1='%.1f' x2='%.0f' y2='%.0f' stroke='%s' stroke-opacity='0.25'/>\n", X(p.x), Y(p.y), W - R + 10,
        ly - 4, p.colour.c_str());
    ly += 14;
  }
  add("<text x='%.0f' y='%.0f'>dots: the model; squares: the baseline; dashed roofs: 1 thread</text>\n", L, H - 4);
  svg += "</svg>\n";
  write_file_atomic(path, std::vector<std::uint8_t>(svg.begin(), svg.end()));
  std::printf("wrote %s\n", path.c_str());
}

// zhskin bench's options beyond BenchArgs (stages.hpp, shared with zhskin demo).
struct BenchOptions {
  std::string isa;         // kernels to measure ("" = default_isa(), "all", or a comma list)
  std::string plot, from;  // roofline SVG to write; a saved bench JSON to plot instead of measuring
};

// --from: replot a saved bench JSON, measure nothing.
void replot_saved(const BenchOptions& o) {
  if (o.plot.empty()) fail("bench: --from needs --plot");
  const std::vector<std::uint8_t> bytes = read_file(o.from);
  nlohmann::json saved;
  try {
    saved = nlohmann::json::parse(bytes.begin(), bytes.end());
  } catch (const std::exception& e) {
    fail(o.from, std::string("not a bench JSON: ") + e.what());
  }
  write_roofline_svg(saved, o.plot);
}

// --paths: which of the cpu and gpu paths to measure.
void parse_paths(const std::string& paths, bool& want_cpu, bool& want_gpu) {
  for (std::size_t b = 0; b <= paths.size();) {
    const std::size_t e = std::min(paths.find(',', b), paths.size());
    const std::string p = paths.substr(b, e - b);
    if (p == "cpu") want_cpu = true;
    else if (p == "gpu") want_gpu = true;
    else fail("bench: unknown path '" + p + "' in --paths (expected cpu, gpu or cpu,gpu)");
    b = e + 1;
}
}

// The ISAs to measure: --isa (a list, or all), else the one the engine picks (ZHSKIN_ISA or the best).
std::vector<Isa> bench_isas(const std::string& isa_option) {
  std::vector<Isa> isas;
  if (isa_option.empty()) {
    isas.push_back(default_isa());
  } else if (isa_option == "all") {
    for (Isa isa : available_isas()) isas.insert(isas.begin(), isa);  // best first
  } else {
    for (std::size_t b = 0; b <= isa_option.size();) {
      const std::size_t e = std::min(isa_option.find(',', b), isa_option.size());
      const std::string name = isa_option.substr(b, e - b);
      const std::optional<Isa> isa = parse_isa(name);
      if (!isa) fail("bench: unknown ISA '" + name + "' in --isa (expected scalar, avx2, avx512, amx or all)");
      if (!isa_supported(*isa)) fail("bench: ISA " + name + " is not available on this machine");
      isas.push_back(*isa);
      b = e + 1;
    }
}
  return isas;
}

// The machine's figures of this run: STREAM triad and FMA throughput (AVX2 and, where the CPU
// runs it, AVX-512), for all threads and one.
struct Machine {
  double stream = 0, stream1 = 0, fma = 0, fma1 = 0, fma512 = 0, fma512_1 = 0;
  Roofs roofs(int threads, Isa isa) const {
    const bool one = threads == 1;
    const bool wide = isa == Isa::avx512 || isa == Isa::amx;  // (the FMA roof: tiles only serve crowds)
    return Roofs{one ? stream1 : stream, wide ? (one ? fma512_1 : fma512) : (one ? fma1 : fma)};
  }
};

// Measures the machine, prints its figures and adds them to j["machine"].
Machine measure_machine(int all, Isa measured, nlohmann::json& j) {
  Machine m;
  std::printf("machine: measuring STREAM triad and FMA throughput (%d threads)...\n", all);
  m.stream = stream_triad_gbps(all), m.stream1 = stream_triad_gbps(1);
  m.fma = fma_gflops(all, Isa::avx2), m.fma1 = fma_gflops(1, Isa::avx2);
  std::vector<std::string> available;
  for (Isa isa : available_isas()) available.push_back(isa_name(isa));
  j["machine"] = {{"threads", all}, {"stream_gbps", m.stream}, {"stream_gbps_1thread", m.stream1},
                  {"fma_gflops", m.fma}, {"fma_gflops_1thread", m.fma1}, {"isa", isa_name(measured)},
                  {"isas_available", available}, {"baseline_isa", "x86-64-v3"}};
  if (isa_supported(Isa::avx512)) {
    m.fma512 = fma_gflops(all, Isa::avx512), m.fma512_1 = fma_gflops(1, Isa::avx512);
    j["machine"]["fma512_gflops"] = m.fma512;
    j["machine"]["fma512_gflops_1thread"] = m.fma512_1;
  }
  std::printf("  stream %.1f GB/s (1 thread %.1f), FMA (AVX2) %.1f GFLOP/s (1 thread %.1f)", m.stream, m.stream1, m.fma, m.fma1);
  if (m.fma512 > 0) std::printf(", FMA (AVX-512) %.1f GFLOP/s (1 thread %.1f)", m.fma512, m.fma512_1);
  std::printf("\n");
  return m;
}

// The model's figures in the bench JSON, and a line saying what it is.
void describe_model(const PoseModel& model, const std::string& model_path, nlohmann::json& j) {
  j["model_mb"] = double(model_file_bytes(model_path)) / 1e6;  // file bytes / 1e6, as everywhere
  j["vertices"] = model.vertex_count();
  j["target"] = model_target_name(model.target);
  j["kind"] = model.kind_name();
  j["storage"] = coefficient_storage_name(model.storage);
  j["lobes"] = model.lobes;
  j["features"] = model.feature_count();
  j["inputs"] = model.input_count();  // step-1 inputs u: the features, or [g(x); 1]
  j["params_per_vertex"] = model.params_per_vertex;
  std::printf("model: %s target, %s, %zu vertices, %zu step-1 inputs x %d parameters per vertex, %s coefficients\n",
              model_target_name(model.target), model.kind_name(), model.vertex_count(), model.input_count(),
              model.params_per_vertex, j["storage"].get<std::string>().c_str());
}

// What the CPU cases of one run share.
struct CpuRun {
  const PoseModel& model;
  const PoseModel* baseline;  // measured alternately with the model, or null
  Scenario& sc;
  Scenario& base_sc;          // the baseline's
  double rt;                  // a ray-traced frame's seconds
  const Machine& machine;
  int all;                    // threads of the "all threads" cases
  double seconds;             // per case
};

// One CPU case: K characters on `threads` threads with the kernels of isa (and the baseline's, when
// there is one, alternately), printed; its JSON.
nlohmann::json run_cpu_case(const CpuRun& run, Isa isa, ShadeEngine& engine, ShadeEngine* base_engine,
                            double shade_flops_v, std::size_t K, int threads) {
  const double n = double(run.model.vertex_count());
  const Brdf probe = phong_brdf(16);
  const double secs = K == 256 ? std::max(run.seconds, 2.0) : run.seconds;
  CaseResult r, rb;
  if (base_engine) std::tie(r, rb) = run_side_by_side(engine, run.sc, *base_engine, run.base_sc, K, threads, secs);
  else r = run_case(engine, run.sc, K, threads, secs, true);
  const CaseResult u = run_case(engine, run.sc, K, threads, secs / 2, false);
  const double bytes = K == 1 ? engine.bytes_per_frame() : engine.crowd_bytes_per_frame(K);
  const double flops = double(K) * (engine.synthesis_flops() + n * shade_flops_v);
  // The ray-traced frame, per character, plus our shading of it (same steps 2-5).
  const double rt_frame = double(K) * run.rt + 1.0 / r.fps;
  nlohmann::json cj = {{"name", K == 1 ? std::string("character") : "crowd_" + std::to_string(K)},
                       {"characters", K},
                       {"path", "cpu"},
                       {"isa", isa_name(engine.isa())},
                       {"threads", threads},
                       {"frames", r.frames},
                       {"fps", r.fps},
                       {"vertex_shades_per_s", r.fps * n * double(K)},
                       {"bytes_per_frame", bytes},
                       {"achieved_gbps", bytes * r.fps / 1e9},
                       {"flops_per_frame", flops},
                       {"achieved_gflops", flops * r.fps / 1e9},
                       {"speedup_vs_raytrace", rt_frame * r.fps},
                       {"unshadowed_fps", u.fps},
                       {"cost_over_unshadowed", u.fps / r.fps}};
  cj.update(bounds_json(bytes, flops, r.fps, run.machine.roofs(threads, isa)));
  std::printf("%-10s K=%3zu threads=%d %-6s: %9.1f fps, %.3g vertex-shades/s, %.1f GB/s, %.1f GFLOP/s; bounds "
              "%.0f fps (bandwidth), %.0f fps (flops): %.0f %% of the lower; %.0fx vs ray tracing, %.2fx the "
              "unshadowed cost\n",
              cj["name"].get<std::string>().c_str(), K, threads, isa_name(isa), r.fps, r.fps * n * double(K),
              bytes * r.fps / 1e9, flops * r.fps / 1e9, cj["bandwidth_bound_fps"].get<double>(),
              cj["flop_bound_fps"].get<double>(), 100 * cj["fraction_of_bound"].get<double>(), rt_frame * r.fps,
              u.fps / r.fps);
  if (base_engine) {
    const double bb = K == 1 ? base_engine->bytes_per_frame() : base_engine->crowd_bytes_per_frame(K);
    const double bf = double(K) * (base_engine->synthesis_flops() + n * base_engine->shading_flops_per_vertex(probe));
    cj["baseline_fps"] = rb.fps;
    cj["fps_over_baseline"] = r.fps / rb.fps;
    cj["baseline_bytes_per_frame"] = bb;
    cj["baseline_flops_per_frame"] = bf;
    nlohmann::json bj = bounds_json(bb, bf, rb.fps, run.machine.roofs(threads, isa));
    for (const char* key : {"bandwidth_bound_fps", "flop_bound_fps", "bound", "fraction_of_bound"})
      cj[std::string("baseline_") + key] = bj[key];
    std::printf("%-10s K=%3zu threads=%d %-6s: %9.1f fps the baseline (%s, %s), %.0f %% of its lower bound: the "
                "model runs at %.2fx its rate\n",
                "", K, threads, isa_name(isa), rb.fps, run.baseline->kind_name(), model_target_name(run.baseline->target),
                100 * bj["fraction_of_bound"].get<double>(), r.fps / rb.fps);
  }
  return cj;
}

// The "cpu" path cases: K in crowds ({1, 16, 256}, or none) for 1 and all threads, per ISA, added to
// j["cases"]; j["model_coefficient_mb"] as the first ISA's engine reads them.
void run_cpu_cases(const CpuRun& run, const std::vector<Isa>& isas, const std::vector<std::size_t>& crowds,
                   nlohmann::json& j) {
  const Brdf probe = phong_brdf(16);
  for (Isa isa : isas) {
    const ShadeOptions options{.storage = {}, .isa = isa};
    ShadeEngine engine(run.model, options);
    if (isa == isas.front()) j["model_coefficient_mb"] = engine.model_bytes_per_frame() / 1e6;  // as the engine reads them
    const double shade_flops_v = engine.shading_flops_per_vertex(probe, true);
    // The baseline (the paper's linear model): every CPU case measured alternately with the model.
    std::unique_ptr<ShadeEngine> base_engine;
    if (run.baseline) base_engine = std::make_unique<ShadeEngine>(*run.baseline, options);
    for (std::size_t K : crowds)
      for (int threads : {1, run.all})
        j["cases"].push_back(run_cpu_case(run, isa, engine, base_engine.get(), shade_flops_v, K, threads));
  }
}

// Step 1 alone for the crowd of 256 as one matrix-matrix product (synthesize_crowd: the GPU
// path's step 1 with --synthesis cpu) against the FMA bound. shade_crowd itself runs step 1
// per vertex block inside its shading loop.
void run_crowd_synthesis(const PoseModel& model, Scenario& sc, const Machine& machine, int all, nlohmann::json& j) {
  ShadeEngine engine(model);
  const std::size_t K = 256, U = model.input_count();
  std::vector<float> inputs(K * U), params;
  InputScratch scratch;
  for (std::size_t k = 0; k < K; ++k) {
    const std::vector<float>& u =
        checked_inputs(model, pose_features(model.character, model.feature_spec, sc.random_pose()), scratch);
    std::copy(u.begin(), u.end(), inputs.begin() + k * U);
  }
  for (int threads : {1, all}) {
    const ThreadLimit gc(threads);
    engine.synthesize_crowd(inputs, K, params);  // warm
    double best = 1e300;
    for (int rep = 0; rep < 5; ++rep) {
      const auto t0 = Clock::now();
      engine.synthesize_crowd(inputs, K, params);
      best = std::min(best, seconds_since(t0));
    }
    const double gflops = double(K) * engine.synthesis_flops() / best / 1e9;
    const double bound = threads == 1 ? machine.fma1 : machine.fma;
    j["crowd_256_synthesis"].push_back(
        {{"threads", threads}, {"ms", best * 1e3}, {"gflops", gflops}, {"fraction_of_fma", gflops / bound}});
    std::printf("crowd of 256, step 1 alone (synthesize_crowd, AVX2), %d threads: %.2f ms, %.1f GFLOP/s = %.0f %% of "
                "the AVX2 FMA loop\n",
                threads, best * 1e3, gflops, 100 * gflops / bound);
  }
}

void run_bench(const BenchArgs& a, const BenchOptions& o) {
  if (!o.plot.empty()) check_output_file(o.plot);
  if (!o.from.empty()) return replot_saved(o);
  if (!a.json.empty()) check_output_file(a.json);
  bool want_cpu = false, want_gpu = false;
  parse_paths(a.paths, want_cpu, want_gpu);
  std::string model_path = a.model, baseline_path = a.baseline;
  if (model_path.empty()) std::tie(model_path, baseline_path) = cached_default_models();
  const PoseModel model = load_model(model_path);
  std::unique_ptr<PoseModel> baseline;
  if (!baseline_path.empty()) {
    baseline = std::make_unique<PoseModel>(load_model(baseline_path));
    if (baseline->vertex_count() != model.vertex_count() || baseline->character.joints.size() != model.character.joints.size())
      fail(baseline_path, "the baseline model is of another character than " + model_path);
  }
  const EnvironmentMap env = load_environment(a.env);  // every input read before the machine is measured
  const int all = tbb::info::default_concurrency();
  const std::vector<Isa> isas = bench_isas(o.isa);
  nlohmann::json j;
  const Machine machine = measure_machine(all, isas.front(), j);
  describe_model(model, model_path, j);

  Scenario sc;
  sc.model = &model;
  sc.base = project_environment(env);
  sc.box = bounding_box(model.character.rest_positions);
  const double rt = raytrace_frame_seconds(model, sc);
  j["raytrace_frame_ms"] = rt * 1e3;
  std::printf("ray-traced visibility (Embree, 256 rays/vertex): %.2f ms per character frame\n", rt * 1e3);

  j["cases"] = nlohmann::json::array();
  Scenario base_sc = sc;
  if (baseline) {
    base_sc.model = baseline.get();
    j["baseline"] = {{"file", baseline_path}, {"model_mb", double(model_file_bytes(baseline_path)) / 1e6},
                     {"kind", baseline->kind_name()}, {"target", model_target_name(baseline->target)},
                     {"inputs", baseline->input_count()}, {"params_per_vertex", baseline->params_per_vertex},
                     {"storage", coefficient_storage_name(baseline->storage)}};
  }
  const std::vector<std::size_t> cpu_crowds = want_cpu ? std::vector<std::size_t>{1, 16, 256} : std::vector<std::size_t>{};
  run_cpu_cases({model, baseline.get(), sc, base_sc, rt, machine, all, a.seconds}, isas, cpu_crowds, j);
  // The lit modes (hybrid with one light) beside sh, same run (cmd_bench_lit.cpp).
  if (want_cpu) j["lit"] = run_lit_bench(model, env, a.env, isas.front(), all, a.seconds, want_gpu);
  if (want_cpu) run_crowd_synthesis(model, sc, machine, all, j);
  if (want_gpu) {
#ifdef ZHSKIN_HAVE_GL
    run_gpu_cases(model, sc, rt, a.seconds, all, j);
#else
    std::printf("gpu: skipped: this zhskin was built without OpenGL (ZHSKIN_BUILD_GL=OFF)\n");
    j["gpu"] = {{"available", false}, {"reason", "built without OpenGL"}};
#endif
  }
  if (!a.json.empty()) {
    const std::string text = j.dump(2) + "\n";
    write_file_atomic(a.json, std::vector<std::uint8_t>(text.begin(), text.end()));
    std::printf("wrote %s\n", a.json.c_str());
  }
  if (!o.plot.empty()) write_roofline_svg(j, o.plot);
}

}  // namespace

void run_bench(const BenchArgs& a) { run_bench(a, BenchOptions{}); }

namespace {

ZHSKIN_COMMAND([](CLI::App& app) {
  auto* cmd = app.add_subcommand("bench", "Frames per second of the CPU (and GPU) shading for one character and crowds");
  auto a = std::make_shared<BenchArgs>();
  auto o = std::make_shared<BenchOptions>();
  cmd->add_option("MODEL", a->model, "Model file from zhskin fit (default: the default character, baked and fitted once into out/bench-cache)");
  cmd->add_option("--json", a->json, "Write the figures as JSON (docs/formats.md, Bench JSON)");
  cmd->add_option("--baseline", a->baseline,
                  "A second model of the same character (e.g. the paper's linear one) measured alternately with MODEL "
                  "in every CPU case, for side-by-side ratios (default with no MODEL: the cached paper model)");
  cmd->add_option("--env", a->env, "Environment map for the lighting")->capture_default_str();
  cmd->add_option("--seconds", a->seconds, "Seconds per case (at least)")->capture_default_str();
  cmd->add_option("--paths", a->paths,
                  "Shading paths to measure, comma separated: cpu, gpu (the OpenGL 4.5 compute path; skipped "
                  "with a message when no device offers OpenGL 4.5)")
      ->capture_default_str();
  cmd->add_option("--isa", o->isa,
                  "Kernels to measure, comma separated: scalar, avx2, avx512, amx, or all (default: the best this CPU "
                  "runs, or ZHSKIN_ISA)");
  cmd->add_option("--plot", o->plot, "Write the roofline of the CPU cases as SVG (with --from: of a saved bench JSON)");
  cmd->add_option("--from", o->from, "With --plot: replot this bench JSON instead of measuring");
  cmd->callback([a, o] { run_bench(*a, *o); });
});

}  // namespace
}  // namespace zhskin::cli
