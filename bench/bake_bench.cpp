// Bake throughput on the default character (X/BCN_Epileptic.X), every option side by side in
// one run (issue 25, docs/bake.md "Throughput"):
//   BM_PoseOption   one pose at a time, BVH build included: BVH quality (low, medium, high,
//                   one dynamic BVH refitted across the poses), robust flag or not, and how
//                   the rays go to Embree (16 directions of one vertex per rtcOccluded16
//                   packet, one direction of 16 neighbouring vertices per packet, or one
//                   vertex's directions as one rtcOccluded1M stream), on 8 of the 120 clip
//                   frames at 1024 rays and 24 synthetic (perturb) poses at 256;
//   BM_BakeFrames   whole frame loops (features, skinning, build, trace): today's (one frame
//                   at a time, medium/robust BVH, vertex packets) beside bake_frames, the
//                   product's, on the 120 clip frames at 1024 rays and 2000 perturb poses
//                   at 256.
// Every option computes the same sums in the same order (bake_kernel.hpp) and says whether
// it gave today's bytes (same_bytes_as_today). Today's configuration is kept here,
// selectable, and nowhere in the product. Threads: all (oneTBB's default).
#include <benchmark/benchmark.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <sys/resource.h>

#include <chrono>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "bake_kernel.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/io.hpp"
#include "zhskin/offline/raycast.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace {

using namespace zhskin;
using namespace zhskin::bake_kernel;
using Clock = std::chrono::steady_clock;

const char* kDefault = "/usr/share/assimp/models/X/BCN_Epileptic.X";
constexpr int kClipRays = 1024, kSyntheticRays = 256, kSyntheticPoses = 2000;

// ---- how the rays go to Embree -----------------------------------------------------------

enum class Scheme { vertex_packets, direction_packets, vertex_stream };

void fill_lane(RayPacket16& p, int j, const Vec3f& o, const Vec3f& d) {
  p.ox[j] = o.x(), p.oy[j] = o.y(), p.oz[j] = o.z();
  p.dx[j] = d.x(), p.dy[j] = d.y(), p.dz[j] = d.z();
  p.tnear[j] = 0.0f, p.tfar[j] = std::numeric_limits<float>::infinity();
  p.time[j] = 0, p.mask[j] = 0xFFFFFFFFu, p.id[j] = std::uint32_t(j), p.flags[j] = 0;
}

// Today's kernel: 16 directions of one vertex per rtcOccluded16 packet.
void trace_vertex_packets(const RayScene& scene, const VertexRays& vr, const DirectionTable& dirs, ShSums& sums) {
  RayPacket16 packet;
  alignas(64) int valid[16];
  for (int k0 = 0; k0 < dirs.traced; k0 += 16) {
    const int count = std::min(16, dirs.traced - k0);
    for (int j = 0; j < 16; ++j) {
      valid[j] = j < count ? -1 : 0;
      fill_lane(packet, j, vr.origin, vr.direction(dirs, k0 + std::min(j, count - 1)));
    }
    scene.occluded16(valid, packet);
    for (int j = 0; j < count; ++j)
      if (!(packet.tfar[j] < 0)) sums.add_visible(dirs, k0 + j);
  }
}

// One direction of 16 neighbouring vertices per packet: vertices first..first+count-1.
void trace_direction_packets(const SkinnedMesh& mesh, const RayScene& scene, const DirectionTable& dirs, int rays,
                             float offset, std::size_t first, int count, float* vis, float* vis_cos) {
  VertexTwist twist[16];
  VertexRays vr[16];
  ShSums sums[16];
  for (int j = 0; j < count; ++j) {
    twist[j] = vertex_twist(1, first + j);
    vr[j] = vertex_rays(mesh, first + j, offset, twist[j]);
  }
  RayPacket16 packet;
  alignas(64) int valid[16];
  for (int k = 0; k < dirs.traced; ++k) {
    for (int j = 0; j < 16; ++j) {
      const int jj = std::min(j, count - 1);
      valid[j] = j < count ? -1 : 0;
      fill_lane(packet, j, vr[jj].origin, vr[jj].direction(dirs, k));
    }
    scene.occluded16(valid, packet);
    for (int j = 0; j < count; ++j)
      if (!(packet.tfar[j] < 0)) sums[j].add_visible(dirs, k);
  }
  for (int j = 0; j < count; ++j)
    store_sums(sums[j], twist[j], rays, vis + (first + j) * kShCoeffs,
               vis_cos ? vis_cos + (first + j) * kShCoeffs : nullptr);
}

void bake_direction_packets(const SkinnedMesh& mesh, const RayScene& scene, int rays, float offset, float* vis,
                            float* vis_cos) {
  const auto table = direction_table(rays);
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, mesh.count, 16), [&](const tbb::blocked_range<std::size_t>& r) {
    for (std::size_t v = r.begin(); v < r.end(); v += 16)
      trace_direction_packets(mesh, scene, *table, rays, offset, v, int(std::min<std::size_t>(16, r.end() - v)), vis, vis_cos);
  });
}

void bake_pose_with(Scheme scheme, const SkinnedMesh& mesh, const RayScene& scene, int rays, float offset, float* vis,
                    float* vis_cos) {
  if (scheme == Scheme::direction_packets) return bake_direction_packets(mesh, scene, rays, offset, vis, vis_cos);
  const auto trace = scheme == Scheme::vertex_packets ? trace_vertex_packets : trace_vertex_stream;
  bake_vertices(mesh, rays, offset, 1, vis, vis_cos,
                [&](const VertexRays& vr, const DirectionTable& dirs, ShSums& sums) { trace(scene, vr, dirs, sums); });
}

// ---- the options -------------------------------------------------------------------------

struct Option {
  const char* name;
  RaySceneOptions scene;
  Scheme scheme;
};

// "robust": RTC_SCENE_FLAG_ROBUST (watertight triangle test, today's); "fast": without it.
const std::vector<Option>& options() {
  using Q = BvhQuality;
  static const std::vector<Option> all = {
      {"today: medium/robust/vertex-packets", {Q::medium, true}, Scheme::vertex_packets},
      {"low/robust/vertex-packets", {Q::low, true}, Scheme::vertex_packets},
      {"high/robust/vertex-packets", {Q::high, true}, Scheme::vertex_packets},
      {"refit/robust/vertex-packets", {Q::refit, true}, Scheme::vertex_packets},
      {"medium/fast/vertex-packets", {Q::medium, false}, Scheme::vertex_packets},
      {"high/fast/vertex-packets", {Q::high, false}, Scheme::vertex_packets},
      {"medium/robust/direction-packets", {Q::medium, true}, Scheme::direction_packets},
      {"medium/fast/direction-packets", {Q::medium, false}, Scheme::direction_packets},
      {"low/robust/vertex-stream", {Q::low, true}, Scheme::vertex_stream},
      {"medium/robust/vertex-stream", {Q::medium, true}, Scheme::vertex_stream},
      {"high/robust/vertex-stream", {Q::high, true}, Scheme::vertex_stream},
      {"refit/robust/vertex-stream", {Q::refit, true}, Scheme::vertex_stream},
      {"low/fast/vertex-stream", {Q::low, false}, Scheme::vertex_stream},
      {"medium/fast/vertex-stream (the product's)", {Q::medium, false}, Scheme::vertex_stream},
      {"high/fast/vertex-stream", {Q::high, false}, Scheme::vertex_stream},
      {"refit/fast/vertex-stream", {Q::refit, false}, Scheme::vertex_stream},
  };
  return all;
}

// ---- the poses ---------------------------------------------------------------------------

struct Fixture {
  Bake plan;                                  // 120 clip frames, then kSyntheticPoses perturb poses, none baked
  std::vector<std::size_t> clip, synthetic;   // their frame indices
  std::vector<SkinnedMesh> clip_sample, synthetic_sample;  // the poses BM_PoseOption bakes
  float offset = 0;
  bool ok = false;
};

Fixture& fixture() {
  static Fixture f;
  static const bool initialised = [] {
    if (!std::filesystem::exists(kDefault)) return true;
    BakeSettings s;
    s.rays = kClipRays;
    s.augment_rays = kSyntheticRays;
    s.augment = parse_bake_augment("perturb:" + std::to_string(kSyntheticPoses) + ":0.3");
    BakeRun plan_only;
    plan_only.frame_filter = [](std::size_t) { return false; };
    f.plan = bake_visibility(import_character(kDefault).character, s, plan_only).bake;
    for (std::size_t i = 0; i < f.plan.frame_count(); ++i) (f.plan.frames[i].is_clip() ? f.clip : f.synthetic).push_back(i);
    const Skinner skinner(f.plan.character);
    auto sample = [&](const std::vector<std::size_t>& frames, std::size_t count, std::vector<SkinnedMesh>& out) {
      for (std::size_t i = 0; i < count; ++i) skinner.skin_pose(f.plan.poses[frames[i * frames.size() / count]], out.emplace_back());
    };
    sample(f.clip, 8, f.clip_sample);            // every 15th clip frame
    sample(f.synthetic, 24, f.synthetic_sample);
    f.offset = float(s.offset_fraction * bounding_box(f.plan.character.rest_positions).diagonal());
    f.ok = true;
    return true;
  }();
  (void)initialised;
  return f;
}

// Every option must give today's bytes, or say it does not: a hash of the rows baked,
// compared with today's (option 0 / loop 0, run earlier in this process, as the benchmarks
// are registered) in the counter same_bytes_as_today.
std::uint64_t hash_rows(std::uint64_t h, const float* rows, std::size_t count) {
  return fnv1a64(rows, count * sizeof(float), h);
}

void report_same_bytes(benchmark::State& state, std::uint64_t& today, bool is_today, std::uint64_t h) {
  if (is_today) today = h;
  else if (today != 0) state.counters["same_bytes_as_today"] = h == today;
}

// CPU seconds of the whole process (every thread): rays per CPU second do not depend on how
// much of the machine other jobs leave, as rays per wall second do.
double process_cpu_seconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  auto s = [](const timeval& t) { return double(t.tv_sec) + 1e-6 * double(t.tv_usec); };
  return s(u.ru_utime) + s(u.ru_stime);
}

void report(benchmark::State& state, double traced_rays, double poses, double seconds, double build_seconds,
            double cpu_seconds) {
  state.counters["Mrays/s"] = traced_rays / seconds / 1e6;
  state.counters["Mrays/cpu_s"] = traced_rays / cpu_seconds / 1e6;
  state.counters["pose_ms"] = 1e3 * seconds / poses;
  if (build_seconds > 0) state.counters["build_ms"] = 1e3 * build_seconds / poses;
}

// One option, one pose at a time (build + trace), over a sample of clip frames (arg 1 =
// 1024) or synthetic poses (256). Refit: one scene, built on the first pose, refitted after.
void BM_PoseOption(benchmark::State& state) {
  Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character not installed");
  const Option& o = options()[std::size_t(state.range(0))];
  const int rays = int(state.range(1));
  const std::vector<SkinnedMesh>& poses = rays == kClipRays ? f.clip_sample : f.synthetic_sample;
  state.SetLabel(o.name);
  std::vector<float> vis(poses[0].count * kShCoeffs), vis_cos(vis.size());
  RayScene scene(o.scene);
  double seconds = 0, build_seconds = 0, count = 0;
  std::uint64_t h = fnv1a64(nullptr, 0);
  const double cpu0 = process_cpu_seconds();
  for (auto _ : state) {
    for (const SkinnedMesh& m : poses) {
      const auto t0 = Clock::now();
      scene.build(m.px.data(), m.py.data(), m.pz.data(), m.count, f.plan.character.triangles);
      const auto t1 = Clock::now();
      bake_pose_with(o.scheme, m, scene, rays, f.offset, vis.data(), vis_cos.data());
      build_seconds += std::chrono::duration<double>(t1 - t0).count();
      seconds += std::chrono::duration<double>(Clock::now() - t0).count();
      if (count++ < double(poses.size())) h = hash_rows(hash_rows(h, vis.data(), vis.size()), vis_cos.data(), vis.size());
    }
  }
  report(state, count * double(poses[0].count) * (rays / 2), count, seconds, build_seconds,
         process_cpu_seconds() - cpu0);
  static std::uint64_t today[2] = {0, 0};
  report_same_bytes(state, today[rays == kClipRays], state.range(0) == 0, h);
}

void pose_option_args(benchmark::internal::Benchmark* b) {
  for (int rays : {kClipRays, kSyntheticRays})
    for (std::size_t i = 0; i < options().size(); ++i) b->Args({std::int64_t(i), rays});
}
// Three repetitions each, back to back: docs/bake.md takes their medians (other jobs share the machine).
BENCHMARK(BM_PoseOption)->Apply(pose_option_args)->Unit(benchmark::kMillisecond)->UseRealTime()->Repetitions(3);

// ---- whole frame loops -------------------------------------------------------------------

// Today's frame loop: one frame at a time (its vertices over the threads), one scene.
void bake_frames_one_at_a_time(Bake& bake, const std::vector<std::size_t>& todo, const Option& o, float offset) {
  const Skinner skinner(bake.character);
  SkinnedMesh mesh;
  RayScene scene(o.scene);
  const std::size_t nv = bake.vertex_count(), fw = bake.feature_spec.size();
  for (std::size_t f : todo) {
    pose_features(bake.character, bake.feature_spec, bake.poses[f], &bake.features[f * fw]);
    skinner.skin_pose(bake.poses[f], mesh);
    scene.build(mesh.px.data(), mesh.py.data(), mesh.pz.data(), mesh.count, bake.character.triangles);
    bake_pose_with(o.scheme, mesh, scene, bake.settings.rays_for(bake.frames[f]), offset,
                   &bake.visibility[f * nv * kShCoeffs],
                   f < bake.cos_frame_count() ? &bake.visibility_cos[f * nv * kShCoeffs] : nullptr);
  }
}

struct Loop {
  const char* name;
  int option;  // index into options() of a one-frame-at-a-time loop; -1: bake_frames (the product)
};
const Loop kLoops[] = {{"today: one frame at a time, medium/robust/vertex-packets", 0},
                       {"one frame at a time, medium/robust/vertex-stream", 9},
                       {"one frame at a time, medium/fast/vertex-stream", 13},
                       {"bake_frames: a frame per thread at once, medium/fast/vertex-stream (the product)", -1}};

// arg 0: the loop (kLoops); arg 1: 0 the 120 clip frames (1024 rays), 1 the perturb poses (256).
void BM_BakeFrames(benchmark::State& state) {
  Fixture& f = fixture();
  if (!f.ok) return state.SkipWithError("default character not installed");
  const Loop& loop = kLoops[state.range(0)];
  const std::vector<std::size_t>& todo = state.range(1) == 0 ? f.clip : f.synthetic;
  state.SetLabel(loop.name);
  Bake& bake = f.plan;
  double seconds = 0, traced = 0;
  const double cpu0 = process_cpu_seconds();
  for (auto _ : state) {
    const auto t0 = Clock::now();
    if (loop.option < 0) bake_frames(bake, todo, [](std::size_t) { return true; });
    else bake_frames_one_at_a_time(bake, todo, options()[std::size_t(loop.option)], f.offset);
    seconds += std::chrono::duration<double>(Clock::now() - t0).count();
    for (std::size_t i : todo) traced += double(bake.vertex_count()) * (bake.settings.rays_for(bake.frames[i]) / 2);
  }
  report(state, traced, double(todo.size()) * double(state.iterations()), seconds, 0, process_cpu_seconds() - cpu0);
  std::uint64_t h = fnv1a64(nullptr, 0);
  const std::size_t row = bake.vertex_count() * kShCoeffs;
  for (std::size_t i : todo) {
    h = hash_rows(h, bake.vis(i, 0), row);
    if (i < bake.cos_frame_count()) h = hash_rows(h, bake.vis_cos(i, 0), row);  // clip frames only
  }
  static std::uint64_t today[2] = {0, 0};
  report_same_bytes(state, today[state.range(1)], state.range(0) == 0, h);
  state.counters["rows_hash"] = double(h >> 12);  // 52 bits, exact in a double: equal rows, equal values
}
BENCHMARK(BM_BakeFrames)
    ->ArgsProduct({{0, 1, 2, 3}, {0, 1}})
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime()
    ->Iterations(1);

}  // namespace
