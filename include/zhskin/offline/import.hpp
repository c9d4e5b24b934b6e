// Offline import of skinned, animated meshes through assimp (X, FBX, glTF2, Collada, ...)
// into the runtime Character (zhskin/runtime/character.hpp). Part of zhskin_offline.
//
// What the importer does (docs/characters.md has the details and the measured counts):
//   * every triangle mesh of the scene is merged into one vertex array in character
//     space at the bind pose (a skinned mesh's vertices placed by its bones' bind
//     matrices, C = G_bone · offset at the rest pose, an unskinned one by its node's
//     global transform), so that skinning at the rest pose gives the stored rest geometry
//     back; joints whose file transform is not the skin's bind take the bind as their rest
//     transform, the clips keeping the file's value as keys (warning). Then welded:
//     two split vertices become one when their positions agree within
//     weld_position_tolerance · (bounding-box diagonal), their normals within
//     weld_normal_degrees and every bone weight within weld_weight_tolerance;
//   * all bone weights are kept (no top-k), merged per bone, renormalised to sum 1
//     (a warning when some vertex was off by more than 1e-3); vertices without weights
//     ride rigidly on their mesh's node;
//   * missing or zero normals: area-weighted face normals averaged over the vertices
//     that share a position (a smooth surface), with a warning;
//   * animations: times in seconds = ticks / ticks_per_second, ticks_per_second 0 ->
//     default_ticks_per_second (warning); keys past the stated duration extend it
//     (warning); channels on nodes that are not joints are dropped (warning).
// Bad input (missing, unreadable or corrupt file, no triangles, NaN positions, bones
// naming no node, ...) throws zhskin::Error with one line naming the file; what can be
// repaired is repaired and listed in warnings.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "zhskin/runtime/character.hpp"

namespace zhskin {

struct ImportOptions {
  double weld_position_tolerance = 1e-6;  // relative to the bounding-box diagonal
  double weld_normal_degrees = 1.0;       // normals closer than this weld
  double weld_weight_tolerance = 1e-4;    // per bone weight
  double default_ticks_per_second = 25.0; // used when the file says 0
  // Run assimp and the conversion in a child process (fork): a crash inside assimp on a
  // hostile file becomes an Error ("the importer crashed") instead of taking the caller
  // down (docs/robustness.md). The fuzzer turns it off to see the crashes.
  bool isolate = true;
  // With isolate: the child's CPU-time limit (RLIMIT_CPU), against files that send assimp
  // into a near-endless loop; 0: none.
  int isolate_cpu_seconds = 600;
};

struct ImportReport {
  std::size_t meshes = 0;           // triangle meshes merged
  std::size_t raw_vertices = 0;     // split vertices as assimp gives them (no join)
  std::size_t welded_vertices = 0;  // after our weld
  std::size_t raw_triangles = 0;    // triangles read
  std::size_t triangles = 0;        // kept (degenerate ones dropped)
  std::size_t skin_bones = 0;       // aiBones over all meshes (before merging per joint)
  std::size_t bone_joints = 0;      // distinct joints named by those aiBones (the "bones")
  std::vector<std::uint32_t> split_to_welded;  // raw vertex (meshes in order) -> welded
  std::vector<std::string> warnings;           // one line each
};

struct ImportedCharacter {
  Character character;
  ImportReport report;
};

// Throws Error("<path>: <problem>").
ImportedCharacter import_character(const std::string& path, const ImportOptions& options = {});

// The same from a file's bytes (assimp's ReadFileFromMemory): name's extension is the
// format hint (none: assimp sniffs the content) and name is what errors are prefixed with.
// Formats that refer to other files (.obj's .mtl, .gltf's buffers) find none. Used by the
// import fuzzer (fuzz/).
ImportedCharacter import_character_from_memory(const void* data, std::size_t size, const std::string& name,
                                               const ImportOptions& options = {});

// A runtime character file (by its magic) or anything assimp imports.
Character load_any_character(const std::string& path, const ImportOptions& options = {});

}  // namespace zhskin
