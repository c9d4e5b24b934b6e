// The fast CPU shading (shade_fast.hpp).
//   BM_ShadeFrame, BM_CrowdSynthesis: a procedural tube (~2750 vertices) with a dense 2-lobe
//     model: one frame (skin + synthesize + shade), serial and parallel, and the crowd's mat-mat.
//   BM_ShapesSideBySide: the two model shapes the runtime must shade fast, on the default
//     character (X/BCN_Epileptic.X, 2730 vertices), frame for frame in the same loop so that both
//     see the same machine load: the paper's linear model (2 ZH lobes, band1 encoding, 49 inputs
//     x 11 parameters) and the SH pose-code model (K = 64 code outputs + 1 = 65 inputs x 16 SH
//     coefficients), both global, synthetic coefficients of realistic magnitude
//     (synthetic_model.hpp). Counters: fps, GB/s and GFLOP/s of each, and sh_over_linear (the
//     fps ratio). Args: characters (1 or 256), threads, storage (0 float32, 1 float16).
// Whole-character figures with the machine's bandwidth and FMA peak: `zhskin bench` (docs/runtime.md).
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>

#include <chrono>
#include <random>

#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/synthetic_model.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

using namespace zhskin;

namespace {

const PoseModel& model() {
  static const PoseModel m = synthetic_model(make_bending_tube({.segments = 48, .rings = 57}).character,
                                             {.target = ModelTarget::lobes, .encoding = ZhAxisEncoding::kHemisphereXY});
  return m;
}

void BM_ShadeFrame(benchmark::State& state) {
  ShadeEngine engine(model());
  const Character& c = model().character;
  const Threading th = state.range(0) ? Threading::parallel : Threading::serial;
  ShLighting L = ShLighting::Random();
  std::vector<Eigen::Vector3f> rgb;
  double t = 0;
  for (auto _ : state) {
    const Brdf brdf = phong_brdf(2 + 30 * t);
    const Pose pose = sample_clip(c, c.clips[0], t);
    engine.shade(pose, {}, {.lighting = L, .eye = Vec3(1, -3, 1 + t), .brdf = &brdf}, rgb, th);
    benchmark::DoNotOptimize(rgb.data());
    t = t > 0.95 ? 0 : t + 0.05;
  }
  state.counters["vertices"] = double(model().vertex_count());
  state.SetItemsProcessed(state.iterations() * model().vertex_count());
}
BENCHMARK(BM_ShadeFrame)->Arg(0)->Arg(1)->Unit(benchmark::kMicrosecond);

void BM_CrowdSynthesis(benchmark::State& state) {
  ShadeEngine engine(model());
  const std::size_t K = state.range(0), F = model().input_count();
  std::vector<float> f(K * F, 0.3f), params;
  for (auto _ : state) {
    engine.synthesize_crowd(f, K, params, Threading::serial);
    benchmark::DoNotOptimize(params.data());
  }
  state.counters["GFLOP/s"] =
      benchmark::Counter(double(K) * engine.synthesis_flops() * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_CrowdSynthesis)->Arg(16)->Arg(256)->Unit(benchmark::kMillisecond);

// ---- the paper's linear shape against the SH pose-code shape ---------------------------------

const Character& default_character() {
  static const Character c = load_any_character("/usr/share/assimp/models/X/BCN_Epileptic.X");
  return c;
}

// 0: the paper's linear model; 1: the SH pose-code model.
const PoseModel& shape_model(int shape) {
  static const PoseModel linear = synthetic_model(default_character(), {.target = ModelTarget::lobes});
  static const PoseModel sh_code =
      synthetic_model(default_character(), {.target = ModelTarget::sh, .code_outputs = 64, .code_hidden = 32});
  return shape == 0 ? linear : sh_code;
}

void BM_ShapesSideBySide(benchmark::State& state) {
  const std::size_t K = std::size_t(state.range(0));
  const int threads = int(state.range(1));
  const CoefficientStorage storage = state.range(2) ? CoefficientStorage::f16 : CoefficientStorage::f32;
  tbb::global_control gc(tbb::global_control::max_allowed_parallelism, threads);
  const PoseModel* models[2] = {&shape_model(0), &shape_model(1)};
  ShadeEngine linear(*models[0], storage), sh_code(*models[1], storage);
  ShadeEngine* engines[2] = {&linear, &sh_code};
  const Character& c = default_character();
  const Clip& clip = c.clips.front();
  std::mt19937 rng(42);
  std::uniform_real_distribution<double> U(0, 1);
  std::normal_distribution<double> G(0, 1);
  const ShLighting base = ShLighting::Random() + ShLighting::Constant(0.5);
  std::vector<Pose> poses(K);
  std::vector<Eigen::Vector3f> rgb;
  std::vector<std::vector<Eigen::Vector3f>> crowd;
  double seconds[2] = {0, 0};
  for (auto _ : state) {
    // A new pose per character, light rotation, view and α every frame (as zhskin bench).
    state.PauseTiming();
    for (Pose& p : poses) p = sample_clip(c, clip, U(rng) * clip.duration);
    const Brdf brdf = phong_brdf(2 + 62 * U(rng));
    const ShLighting L = rotate_lighting(
        base, Eigen::Quaterniond(G(rng), G(rng), G(rng), G(rng)).normalized().toRotationMatrix());
    const FastShadeFrame frame{.lighting = L, .eye = 3.0 * Vec3(G(rng), G(rng), G(rng)).normalized(), .brdf = &brdf};
    state.ResumeTiming();
    for (int s = 0; s < 2; ++s) {  // the two shapes, frame for frame
      const auto t0 = std::chrono::steady_clock::now();
      if (K == 1) engines[s]->shade(poses[0], {}, frame, rgb);
      else engines[s]->shade_crowd(poses, {}, frame, crowd);
      seconds[s] += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    }
  }
  const double n = double(c.vertex_count()), frames = double(state.iterations());
  const Brdf probe = phong_brdf(16);
  const char* names[2] = {"linear", "sh_code"};
  double fps[2];
  for (int s = 0; s < 2; ++s) {
    fps[s] = frames / seconds[s];
    const double bytes = K == 1 ? engines[s]->bytes_per_frame() : engines[s]->crowd_bytes_per_frame(K);
    const double flops = double(K) * (engines[s]->synthesis_flops() + n * engines[s]->shading_flops_per_vertex(probe));
    state.counters[std::string(names[s]) + "_fps"] = fps[s];
    state.counters[std::string(names[s]) + "_GB/s"] = bytes * fps[s] / 1e9;
    state.counters[std::string(names[s]) + "_GFLOP/s"] = flops * fps[s] / 1e9;
  }
  state.counters["sh_over_linear"] = fps[1] / fps[0];
}
BENCHMARK(BM_ShapesSideBySide)
    ->ArgNames({"K", "threads", "f16"})
    ->ArgsProduct({{1, 256}, {1, 2}, {0, 1}})
    ->MinTime(1.0)
    ->Unit(benchmark::kMillisecond);

// ---- the pose code g (pose_code.hpp): the shipped MLP's shape, 192-256-256-64 -----------------

PoseCode random_mlp(int inputs, std::initializer_list<int> widths, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> G(0, 1);
  PoseCode g;
  g.inputs = inputs;
  g.shift.assign(inputs, 0.1f), g.scale.assign(inputs, 0.9f);
  int in = inputs;
  for (int out : widths) {
    PoseCode::Layer L;
    L.in = in, L.out = out;
    L.weights.resize(std::size_t(in) * out);
    for (float& w : L.weights) w = G(rng) / std::sqrt(float(in));
    L.bias.assign(out, 0.05f);
    g.layers.push_back(std::move(L));
    in = out;
  }
  g.outputs = in;
  g.out_scale.assign(in, 1.5f);
  return g;
}

// Characters per second of g for a crowd (Arg: batch size; 1 = one evaluate() per character).
void BM_PoseCodeMlp(benchmark::State& state) {
  const PoseCode g = random_mlp(192, {256, 256, 64}, 7);
  constexpr std::size_t kChars = 256;
  const std::size_t batch = std::size_t(state.range(0));
  std::vector<std::vector<float>> x(kChars, std::vector<float>(192)), y(kChars, std::vector<float>(64));
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> U(-1, 1);
  for (auto& v : x)
    for (float& f : v) f = U(rng);
  std::vector<const float*> xs(kChars);
  std::vector<float*> ys(kChars);
  for (std::size_t c = 0; c < kChars; ++c) xs[c] = x[c].data(), ys[c] = y[c].data();
  std::vector<float> scratch;
  for (auto _ : state) {
    for (std::size_t c = 0; c < kChars; c += batch)
      g.evaluate_batch(xs.data() + c, ys.data() + c, std::min(batch, kChars - c), scratch);
    benchmark::DoNotOptimize(y[0].data());
  }
  state.SetItemsProcessed(state.iterations() * kChars);
  state.counters["GFLOP/s"] =
      benchmark::Counter(2.0 * g.multiply_adds() * kChars * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_PoseCodeMlp)->Arg(1)->Arg(8)->Arg(256)->Unit(benchmark::kMicrosecond);

}  // namespace
