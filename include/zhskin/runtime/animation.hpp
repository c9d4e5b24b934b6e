// Posing a character (METHOD.md §2): poses, clip sampling, global and skinning matrices.
#pragma once

#include <string>
#include <vector>

#include "zhskin/runtime/character.hpp"

namespace zhskin {

// One local transform per joint.
using Pose = std::vector<Transform>;

Pose rest_pose(const Character& c);  // every joint at bind_local

// Throws Error("<what>: ...") unless the pose has one finite transform per joint of c.
void check_pose(const Character& c, const Pose& pose, const std::string& what);

// Samples a clip at time t (seconds): per component, linear interpolation of
// translation and scale, shortest-path slerp of rotation between the two keys around t;
// before the first key / after the last the end key is held (clamped). Components
// without keys keep the bind value. t is not wrapped (clamp it or wrap it yourself); a t
// that is not finite throws Error (bad argument).
void sample_clip(const Character& c, const Clip& clip, double t, Pose& out);
Pose sample_clip(const Character& c, const Clip& clip, double t);

// n evenly spaced times over [0, duration], endpoints included (n = 1 -> {0}).
std::vector<double> clip_times(const Clip& clip, std::size_t n);

// G_j = root_transform · L_root · ... · L_j for every joint.
void global_matrices(const Character& c, const Pose& pose, std::vector<Mat4>& out);
// S_k = G_joint(k) · inverse_bind_k for every bone.
void skinning_matrices(const Character& c, const std::vector<Mat4>& globals, std::vector<Mat4>& out);
std::vector<Mat4> pose_skinning_matrices(const Character& c, const Pose& pose);

}  // namespace zhskin
