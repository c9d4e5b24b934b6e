// Where `zhskin render` and `zhskin view` run METHOD.md §5 steps 0-5: one interface over the CPU
// fast path (shade_fast.hpp's ShadeEngine) and the GPU compute path (gl/gpu_shade.hpp's
// GpuShadeEngine, only in a build with OpenGL). The commands pick one by --path cpu|gpu and call
// it the same way; the GPU one needs a current OpenGL 4.5 context for its whole life.
#pragma once

#include <Eigen/Core>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/shade_fast.hpp"

namespace zhskin::cli {

enum class ShadingKind { cpu, gpu };

// "cpu" -> cpu, "gpu" -> gpu (the commands' --path values, checked by CLI11).
ShadingKind parse_shading_kind(const std::string& path);

// Whether this build has the GPU compute path.
bool gpu_shading_built();

// Throws Error "--path gpu: this zhskin was built without the GPU compute path" for gpu in a
// build without it; nothing otherwise.
void require_shading_backend(ShadingKind kind);

class ShadingBackend {
 public:
  virtual ~ShadingBackend() = default;

  // "CPU" or "GPU", for captions and messages.
  virtual const char* name() const = 0;

  // Steps 0-5 for one pose (features from the pose), the shades on the CPU in rgb (resized to
  // the vertex count; read back from the GPU). ShadeEngine::shade's errors.
  virtual void shade(const Pose& pose, const FastShadeFrame& frame, std::vector<Eigen::Vector3f>& rgb) = 0;

  // K = poses.size() >= 1 characters of the model, rgb[k] the shade of pose k.
  virtual void shade_crowd(std::span<const Pose> poses, const FastShadeFrame& frame,
                           std::vector<std::vector<Eigen::Vector3f>>& rgb) = 0;

  // Steps 0-5 for drawing: the GPU backend leaves the shades on the GPU (waits for them) and
  // returns their GL buffer (vec4 per vertex, gpu_shade.hpp); the CPU backend fills rgb and
  // returns 0.
  virtual unsigned shade_for_draw(const Pose& pose, const FastShadeFrame& frame, std::vector<Eigen::Vector3f>& rgb) = 0;
};

// The backend of `kind` for `model` (kept by reference: it must outlive the backend). Throws
// require_shading_backend's Error, or the engine's (an invalid model; for gpu no current
// OpenGL 4.5 context or a shader that does not compile).
std::unique_ptr<ShadingBackend> make_shading_backend(ShadingKind kind, const PoseModel& model);

}  // namespace zhskin::cli
