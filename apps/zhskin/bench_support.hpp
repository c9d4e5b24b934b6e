// The pieces of zhskin bench shared by its files: the machine's roofs (bench_machine.cpp: a
// STREAM-like triad and an FMA-throughput loop), the scenario every case draws its frames from,
// and the GPU cases (bench_gpu.cpp); the CPU cases and the command are in cmd_bench.cpp.
#pragma once

#include <chrono>
#include <cstddef>
#include <nlohmann/json.hpp>
#include <random>
#include <vector>

#include "zhskin/runtime/isa.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/animation.hpp"

namespace zhskin::cli::bench {

using Clock = std::chrono::steady_clock;
inline double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// STREAM triad a = b + s c over 3 × 32 MiB, best of 5, on `threads` threads: GB/s (3 arrays).
double stream_triad_gbps(int threads);

// Independent FMA chains per thread: GFLOP/s (an FMA = 2 flops per lane), in the widest registers
// of the ISA the shading runs (AVX-512: 16 lanes, else AVX2: 8; scalar is measured as AVX2, the
// machine's own FMA peak for a build without vector code).
double fma_gflops(int threads, Isa isa);

// The machine's two roofs for one thread count and ISA (same run): STREAM triad GB/s, FMA GFLOP/s.
struct Roofs {
  double gbps = 0, gflops = 0;
};

// A case's bounds from its bytes and flops per frame: fps at STREAM speed, fps at the FMA peak, and
// the achieved fraction of the lower.
nlohmann::json bounds_json(double bytes, double flops, double fps, const Roofs& roof);

struct Scenario {
  std::mt19937 rng{42};
  const PoseModel* model;
  ShLighting base;
  Box3 box;
  Pose random_pose() {
    const Character& c = model->character;
    if (c.clips.empty()) return rest_pose(c);
    const Clip& clip = c.clips[std::uniform_int_distribution<std::size_t>(0, c.clips.size() - 1)(rng)];
    return sample_clip(c, clip, std::uniform_real_distribution<double>(0, clip.duration)(rng));
  }
  void next_frame(ShLighting& L, Vec3& eye, Brdf& brdf) {
    std::normal_distribution<double> G(0, 1);
    L = rotate_lighting(base, Eigen::Quaterniond(G(rng), G(rng), G(rng), G(rng)).normalized().toRotationMatrix());
    const Vec3 centre = 0.5 * (box.min + box.max);
    eye = centre + 1.5 * box.diagonal() * Vec3(G(rng), G(rng), G(rng)).normalized();
    brdf = phong_brdf(std::uniform_real_distribution<double>(2, 64)(rng));
  }
};

struct CaseResult {
  double fps = 0, seconds = 0;
  int frames = 0;
};

// Frames of K characters for >= seconds since t_all (and at least 3): new poses each frame (not
// timed), then the light rotation, view and α of sc.next_frame and shade(poses, frame), timed.
template <class Shade>
CaseResult time_frames(Scenario& sc, std::size_t K, double seconds, bool shadows, Clock::time_point t_all,
                       Shade&& shade) {
  std::vector<Pose> poses(K);
  ShLighting L;
  Vec3 eye;
  Brdf brdf;
  CaseResult r;
  double busy = 0;
  while (r.frames < 3 || seconds_since(t_all) < seconds) {
    for (auto& p : poses) p = sc.random_pose();  // scenario generation is not timed
    const auto t0 = Clock::now();
    sc.next_frame(L, eye, brdf);  // light rotation and operator build: part of the frame
    shade(poses, FastShadeFrame{.lighting = L, .eye = eye, .brdf = &brdf, .shadows = shadows});
    busy += seconds_since(t0);
    ++r.frames;
  }
  r.seconds = busy;
  r.fps = r.frames / busy;
  return r;
}

#ifdef ZHSKIN_HAVE_GL
// The "gpu" path cases: K ∈ {1, 16, 256} with step 1 on the GPU and on the CPU, plus the single
// character with its shades read back, added to j["cases"] (j["gpu"] says which device, or why
// none). rt: the ray-traced frame's seconds; all_threads: the CPU cases' thread count to compare.
void run_gpu_cases(const PoseModel& model, Scenario& sc, double rt, double seconds, int all_threads,
                   nlohmann::json& j);
#endif

}  // namespace zhskin::cli::bench
