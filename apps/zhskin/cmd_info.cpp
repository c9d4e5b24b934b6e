// `zhskin info FILE [--clip NAME=CLIP:START-END ...] [--json]`: what a character file holds:
// vertices (raw and welded), triangles, joints and skin bones, moving joints, animations
// (names, durations, key counts, the span of their key times and their keyed ranges, so that
// several motions in one clip can be found), the bounding box (the bind pose's) and the
// import warnings. FILE is anything assimp reads or a runtime character file (ZHSKCHAR);
// --clip adds named sub-clips first (zhskin/runtime/sub_clip.hpp).
#include <nlohmann/json.hpp>

#include <cstdio>
#include <iostream>
#include <set>

#include "command.hpp"
#include "stages.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/pose_features.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/sub_clip.hpp"

namespace zhskin::cli {

namespace {

struct InfoOptions {
  std::string file;
  std::vector<std::string> clips;  // --clip specs
  bool json = false;
};

std::string range_text(double a, double b, double tps) {
  char buf[96];
  if (tps > 0) std::snprintf(buf, sizeof buf, "%.6g-%.6g s (ticks %.6g-%.6g)", a, b, a * tps, b * tps);
  else std::snprintf(buf, sizeof buf, "%.6g-%.6g s", a, b);
  return buf;
}

void run_info(const InfoOptions& o) {
  ImportReport rep;
  Character c;
  const bool runtime_file = is_character_file(o.file);
  if (runtime_file) {
    c = load_character(o.file);
    rep.welded_vertices = c.vertex_count();
    rep.triangles = c.triangle_count();
  } else {
    auto imp = import_character(o.file);
    c = std::move(imp.character);
    rep = std::move(imp.report);
  }
  add_sub_clips(c, o.clips);
  std::set<int> skin_joints;
  for (const auto& b : c.bones) skin_joints.insert(b.joint);
  const auto moving = moving_joints(c);
  const int root = skeleton_root(c);
  const Box3 box = bounding_box(c.rest_positions);

  if (o.json) {
    nlohmann::json j;
    j["file"] = o.file;
    j["format"] = runtime_file ? "zhskin character" : "assimp";
    j["name"] = c.name;
    if (!runtime_file) {
      j["meshes"] = rep.meshes;
      j["raw_vertices"] = rep.raw_vertices;
      j["raw_triangles"] = rep.raw_triangles;
      j["ai_bones"] = rep.skin_bones;
      j["bones"] = rep.bone_joints;
    }
    j["vertices"] = c.vertex_count();
    j["triangles"] = c.triangle_count();
    j["joints"] = c.joints.size();
    if (runtime_file) j["bones"] = skin_joints.size();
    j["skin_matrices"] = c.bones.size();
    j["max_influences"] = c.weights.max_influences();
    j["skeleton_root"] = root >= 0 ? c.joints[root].name : "";
    nlohmann::json mj = nlohmann::json::array();
    for (int m : moving) mj.push_back(c.joints[m].name);
    j["moving_joints"] = mj;
    nlohmann::json aj = nlohmann::json::array();
    for (const auto& cl : c.clips) {
      const ClipKeys k = clip_keys(cl);
      nlohmann::json ranges = nlohmann::json::array();
      for (const auto& [a, b] : k.ranges) ranges.push_back({a, b});
      aj.push_back({{"name", cl.name}, {"duration_s", cl.duration}, {"ticks_per_second", cl.ticks_per_second},
                    {"tracks", cl.tracks.size()}, {"keys", cl.key_count()}, {"key_times", k.distinct_times},
                    {"key_span_s", k.distinct_times ? nlohmann::json{k.first, k.last} : nlohmann::json::array()},
                    {"keyed_ranges_s", ranges}});
    }
    j["animations"] = aj;
    j["bbox_min"] = {box.min.x(), box.min.y(), box.min.z()};
    j["bbox_max"] = {box.max.x(), box.max.y(), box.max.z()};
    j["warnings"] = rep.warnings;
    std::cout << j.dump(2) << "\n";
    return;
  }
  std::printf("file:        %s (%s)\n", o.file.c_str(), runtime_file ? "zhskin character" : "assimp import");
  if (!runtime_file) {
    std::printf("meshes:      %zu\n", rep.meshes);
    std::printf("vertices:    %zu welded (%zu raw split vertices)\n", c.vertex_count(), rep.raw_vertices);
    std::printf("triangles:   %zu (%zu read)\n", c.triangle_count(), rep.raw_triangles);
  } else {
    std::printf("vertices:    %zu\n", c.vertex_count());
    std::printf("triangles:   %zu\n", c.triangle_count());
  }
  std::printf("joints:      %zu\n", c.joints.size());
  std::printf("bones:       %zu (skin matrices %zu, up to %zu influences per vertex)\n",
              runtime_file ? skin_joints.size() : rep.bone_joints, c.bones.size(), c.weights.max_influences());
  std::printf("root joint:  %s\n", root >= 0 ? c.joints[root].name.c_str() : "(none)");
  std::printf("moving joints: %zu\n", moving.size());
  std::printf("animations:  %zu\n", c.clips.size());
  for (const auto& cl : c.clips) {
    std::printf("  %s: %.6g s, %g ticks/s, %zu tracks, %zu keys\n", cl.name.c_str(), cl.duration, cl.ticks_per_second,
                cl.tracks.size(), cl.key_count());
    const ClipKeys k = clip_keys(cl);
    if (k.distinct_times == 0) continue;
    std::printf("    key times: %s, %zu distinct\n", range_text(k.first, k.last, cl.ticks_per_second).c_str(),
                k.distinct_times);
    if (k.ranges.size() > 1) {
      std::string list;
      for (const auto& [a, b] : k.ranges) list += (list.empty() ? "" : "; ") + range_text(a, b, cl.ticks_per_second);
      std::printf("    keyed ranges (split at gaps over %g x the median key spacing): %s\n", kKeyGapFactor, list.c_str());
    }
  }
  std::printf("bbox:        [%.6g %.6g %.6g] .. [%.6g %.6g %.6g] (diagonal %.6g)\n", box.min.x(), box.min.y(), box.min.z(),
              box.max.x(), box.max.y(), box.max.z(), box.diagonal());
  std::printf("warnings:    %zu\n", rep.warnings.size());
  for (const auto& w : rep.warnings) std::printf("  %s\n", w.c_str());
}

}  // namespace

void run_info(const std::string& file, const std::vector<std::string>& clips) {
  run_info(InfoOptions{file, clips, false});
}

ZHSKIN_COMMAND([](CLI::App& app) {
  auto opt = std::make_shared<InfoOptions>();
  auto* sub = app.add_subcommand("info", "Describe a character: mesh, skeleton, animations, warnings");
  sub->add_option("file", opt->file, "a model assimp reads (X, FBX, glTF2, Collada, ...) or a zhskin character file")
      ->required();
  sub->add_option("--clip", opt->clips,
                  "Named sub-clip NAME=CLIP:START-END (seconds, or ticks with a t suffix); repeatable")
      ->allow_extra_args(false);
  sub->add_flag("--json", opt->json, "print JSON instead of text");
  sub->callback([opt] { run_info(*opt); });
});

}  // namespace zhskin::cli
