// The CPU and GPU shading backends (shading_backend.hpp).
#include "shading_backend.hpp"

#include "zhskin/runtime/error.hpp"

#ifdef ZHSKIN_HAVE_GL
#if __has_include("zhskin/gl/gpu_shade.hpp")
#include "zhskin/gl/gpu_shade.hpp"
#define ZHSKIN_SHADING_GPU 1
#endif
#endif

namespace zhskin::cli {
namespace {

class CpuBackend final : public ShadingBackend {
 public:
  explicit CpuBackend(const PoseModel& model) : engine_(model) {}
  const char* name() const override { return "CPU"; }
  void shade(const Pose& pose, const FastShadeFrame& frame, std::vector<Eigen::Vector3f>& rgb) override {
    engine_.shade(pose, {}, frame, rgb);
  }
  void shade_crowd(std::span<const Pose> poses, const FastShadeFrame& frame,
                   std::vector<std::vector<Eigen::Vector3f>>& rgb) override {
    engine_.shade_crowd(poses, {}, frame, rgb);
  }
  unsigned shade_for_draw(const Pose& pose, const FastShadeFrame& frame, std::vector<Eigen::Vector3f>& rgb) override {
    engine_.shade(pose, {}, frame, rgb);
    return 0;
  }

 private:
  ShadeEngine engine_;
};

#ifdef ZHSKIN_SHADING_GPU
class GpuBackend final : public ShadingBackend {
 public:
  explicit GpuBackend(const PoseModel& model) : engine_(model) {}
  const char* name() const override { return "GPU"; }
  void shade(const Pose& pose, const FastShadeFrame& frame, std::vector<Eigen::Vector3f>& rgb) override {
    engine_.shade(pose, {}, frame, rgb);
  }
  void shade_crowd(std::span<const Pose> poses, const FastShadeFrame& frame,
                   std::vector<std::vector<Eigen::Vector3f>>& rgb) override {
    engine_.shade_crowd(poses, {}, frame);
    rgb.resize(poses.size());
    for (std::size_t k = 0; k < poses.size(); ++k) engine_.read_shades(rgb[k], k);
  }
  unsigned shade_for_draw(const Pose& pose, const FastShadeFrame& frame, std::vector<Eigen::Vector3f>&) override {
    engine_.shade(pose, {}, frame);
    engine_.finish();
    return engine_.shades_buffer();
  }

 private:
  gl::GpuShadeEngine engine_;
};
#endif

}  // namespace

ShadingKind parse_shading_kind(const std::string& path) {
  if (path == "cpu") return ShadingKind::cpu;
  if (path == "gpu") return ShadingKind::gpu;
  fail("--path '" + path + "': want cpu or gpu");
}

bool gpu_shading_built() {
#ifdef ZHSKIN_SHADING_GPU
  return true;
#else
  return false;
#endif
}

void require_shading_backend(ShadingKind kind) {
  if (kind == ShadingKind::gpu && !gpu_shading_built())
    fail("--path gpu: this zhskin was built without the GPU compute path");
}

std::unique_ptr<ShadingBackend> make_shading_backend(ShadingKind kind, const PoseModel& model) {
  require_shading_backend(kind);
#ifdef ZHSKIN_SHADING_GPU
  if (kind == ShadingKind::gpu) return std::make_unique<GpuBackend>(model);
#endif
  return std::make_unique<CpuBackend>(model);
}

}  // namespace zhskin::cli
