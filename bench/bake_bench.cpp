// Bake throughput beside Embree's raw packet throughput, in one run, on the default
// character (X/BCN_Epileptic.X): rays/s of bake_pose on 1 and all threads, raw
// rtcOccluded16 rays/s on the same scene and origins, BVH build per frame.
#include <benchmark/benchmark.h>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include <filesystem>
#include <random>
#include <thread>

#include "zhskin/bake.hpp"
#include "zhskin/character_import.hpp"
#include "zhskin/raycast.hpp"

namespace {

using namespace zhskin;

const char* kDefault = "/usr/share/assimp/models/X/BCN_Epileptic.X";

struct Fixture {
  Character character;
  SkinnedMesh mesh;
  RayScene scene;
  float offset = 0;
  std::vector<RayPacket16> packets;  // 32 packets (512 rays) per vertex, hemisphere directions
  bool ok = false;
};

Fixture& fixture() {
  static Fixture f;
  static bool initialised = [] {
    Fixture& x = f;
    if (!std::filesystem::exists(kDefault)) return true;
    x.character = import_character(kDefault).character;
    Skinner(x.character).skin_pose(sample_clip(x.character, x.character.clips[0], 1.0), x.mesh);
    x.scene.build(x.mesh.px.data(), x.mesh.py.data(), x.mesh.pz.data(), x.mesh.count, x.character.triangles);
    x.offset = float(1e-4 * bounding_box(x.character.rest_positions).diagonal());
    std::mt19937 rng(1);
    std::normal_distribution<float> g;
    for (std::size_t v = 0; v < x.mesh.count; ++v)
      for (int p = 0; p < 32; ++p) {
        RayPacket16 r{};
        const Vec3f o = x.mesh.position(v) + x.offset * x.mesh.normal(v);
        for (int j = 0; j < 16; ++j) {
          Vec3f d(g(rng), g(rng), g(rng));
          if (d.dot(x.mesh.normal(v)) < 0) d = -d;
          d.normalize();
          r.ox[j] = o.x(), r.oy[j] = o.y(), r.oz[j] = o.z(), r.dx[j] = d.x(), r.dy[j] = d.y(), r.dz[j] = d.z();
          r.tnear[j] = 0, r.tfar[j] = 1e30f, r.mask[j] = ~0u;
        }
        x.packets.push_back(r);
      }
    x.ok = true;
    return true;
  }();
  (void)initialised;
  return f;
}

int threads_of(const benchmark::State& state) {
  return state.range(0) == 0 ? int(std::max(1u, std::thread::hardware_concurrency())) : int(state.range(0));
}

void BM_EmbreeRawOccluded16(benchmark::State& state) {
  Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character not installed");
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads_of(state));
  std::vector<RayPacket16> work = f.packets;
  alignas(64) int valid[16];
  for (int& v : valid) v = -1;
  for (auto _ : state) {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, work.size(), 256), [&](const tbb::blocked_range<std::size_t>& r) {
      for (std::size_t i = r.begin(); i != r.end(); ++i) {
        for (int j = 0; j < 16; ++j) work[i].tfar[j] = 1e30f;
        f.scene.occluded16(valid, work[i]);
      }
    });
    benchmark::DoNotOptimize(work.data());
  }
  state.SetItemsProcessed(state.iterations() * work.size() * 16);
  state.counters["Mrays/s"] = benchmark::Counter(double(work.size() * 16) * state.iterations() / 1e6, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_EmbreeRawOccluded16)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_BakePose(benchmark::State& state) {
  Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character not installed");
  tbb::global_control limit(tbb::global_control::max_allowed_parallelism, threads_of(state));
  const int rays = 1024;
  std::vector<float> vis(f.mesh.count * kShCoeffs), vcos(f.mesh.count * kShCoeffs);
  for (auto _ : state) {
    bake_pose(f.mesh, f.scene, rays, f.offset, 1, vis.data(), vcos.data());
    benchmark::DoNotOptimize(vis.data());
  }
  const double traced = double(f.mesh.count) * rays / 2;
  state.SetItemsProcessed(state.iterations() * std::int64_t(traced));
  state.counters["Mrays/s"] = benchmark::Counter(traced * state.iterations() / 1e6, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_BakePose)->Arg(1)->Arg(0)->Unit(benchmark::kMillisecond)->UseRealTime();

void BM_BvhBuildPerFrame(benchmark::State& state) {
  Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character not installed");
  RayScene scene;
  for (auto _ : state) scene.build(f.mesh.px.data(), f.mesh.py.data(), f.mesh.pz.data(), f.mesh.count, f.character.triangles);
}
BENCHMARK(BM_BvhBuildPerFrame)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace
