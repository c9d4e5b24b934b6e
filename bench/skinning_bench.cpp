// Skinning of the default character (X/BCN_Epileptic.X, welded): positions, normals,
// tangents and frames per frame, on 1 and 2 threads; and the pose evaluation (clip
// sampling + joint and skinning matrices) that precedes it. Time per frame.
#include <benchmark/benchmark.h>
#include <tbb/task_arena.h>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/import.hpp"

namespace {

const zhskin::Character& default_character() {
  static const zhskin::Character c =
      zhskin::import_character("/usr/share/assimp/models/X/BCN_Epileptic.X").character;
  return c;
}

void BM_SkinDefaultCharacter(benchmark::State& state) {
  const auto& c = default_character();
  const int threads = static_cast<int>(state.range(0));
  const zhskin::Skinner sk(c);
  const auto& clip = c.clip("Epileptisch");
  const auto mats = zhskin::pose_skinning_matrices(c, zhskin::sample_clip(c, clip, 0.4 * clip.duration));
  zhskin::SkinnedMesh out;
  sk.skin(mats, out);
  tbb::task_arena arena(threads);
  const auto mode = threads == 1 ? zhskin::Threading::serial : zhskin::Threading::parallel;
  for (auto _ : state) {
    arena.execute([&] { sk.skin(mats, out, mode); });
    benchmark::DoNotOptimize(out.px.data());
    benchmark::ClobberMemory();
  }
  state.counters["vertices"] = double(c.vertex_count());
  state.counters["influences"] = sk.influences();
  state.SetItemsProcessed(state.iterations() * int64_t(c.vertex_count()));
}
BENCHMARK(BM_SkinDefaultCharacter)->Arg(1)->Arg(2)->Unit(benchmark::kMicrosecond)->UseRealTime();

void BM_PoseDefaultCharacter(benchmark::State& state) {
  const auto& c = default_character();
  const auto& clip = c.clip("Epileptisch");
  zhskin::Pose pose;
  std::vector<zhskin::Mat4> g, s;
  double t = 0;
  for (auto _ : state) {
    zhskin::sample_clip(c, clip, t, pose);
    zhskin::global_matrices(c, pose, g);
    zhskin::skinning_matrices(c, g, s);
    benchmark::DoNotOptimize(s.data());
    t += 0.01;
    if (t > clip.duration) t = 0;
  }
  state.counters["joints"] = double(c.joints.size());
}
BENCHMARK(BM_PoseDefaultCharacter)->Unit(benchmark::kMicrosecond);

void BM_SkinReferenceDefaultCharacter(benchmark::State& state) {
  const auto& c = default_character();
  const auto mats = zhskin::pose_skinning_matrices(c, zhskin::rest_pose(c));
  for (auto _ : state) {
    auto r = zhskin::skin_reference(c, mats);
    benchmark::DoNotOptimize(r.positions.data());
  }
}
BENCHMARK(BM_SkinReferenceDefaultCharacter)->Unit(benchmark::kMicrosecond);

}  // namespace
