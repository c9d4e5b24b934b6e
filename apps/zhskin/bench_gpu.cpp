// zhskin bench's "gpu" path (bench_support.hpp): the OpenGL 4.5 compute shading (gpu_shade.hpp,
// docs/gpu.md) for one character and crowds, beside the CPU path's figures of the same run.
#ifdef ZHSKIN_HAVE_GL
#include <algorithm>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "bench_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gpu_shade.hpp"
#include "zhskin/runtime/animation.hpp"

namespace zhskin::cli::bench {
namespace {

// GPU frames (as run_case: new poses, light rotation, view and α each frame) for >= seconds. A
// frame ends when the GPU has finished (glFinish), the shades left in GPU buffers for drawing, or,
// with readback, once they are back in CPU memory (K = 1 only).
CaseResult run_gpu_case(gl::GpuShadeEngine& engine, Scenario& sc, std::size_t K, double seconds, bool shadows,
                        bool readback) {
  const auto t_all = Clock::now();
  {
    std::vector<Pose> poses(K);
    ShLighting L;
    Vec3 eye;
    Brdf brdf;
    for (int warm = 0; warm < 2; ++warm) {  // shader and buffer warm-up, not timed
      for (auto& p : poses) p = sc.random_pose();
      sc.next_frame(L, eye, brdf);
      engine.shade_crowd(poses, {}, {.lighting = L, .eye = eye, .brdf = &brdf, .shadows = shadows});
      engine.finish();
    }
  }
  std::vector<Eigen::Vector3f> rgb;
  return time_frames(sc, K, seconds, shadows, t_all, [&](const std::vector<Pose>& poses, const FastShadeFrame& frame) {
    engine.shade_crowd(poses, {}, frame);
    if (readback) engine.read_shades(rgb, 0);
    else engine.finish();
  });
}

}  // namespace

// The "gpu" path cases: K ∈ {1, 16, 256} with step 1 on the GPU and on the CPU, plus the single
// character with its shades read back. Skipped, saying why, without an OpenGL 4.5 device.
void run_gpu_cases(const PoseModel& model, Scenario& sc, double rt, double seconds, int all_threads,
                   nlohmann::json& j) {
  std::unique_ptr<gl::HeadlessContext> context;
  try {
    context = gl::HeadlessContext::create();
  } catch (const Error& e) {
    std::printf("gpu: skipped: %s\n", e.what());
    j["gpu"] = {{"available", false}, {"reason", e.what()}};
    return;
  }
  const std::string device = context->renderer();
  j["gpu"] = {{"available", true}, {"renderer", device}, {"version", context->version()},
              {"platform", context->platform()}};
  std::printf("gpu: %s, OpenGL %s, EGL platform %s\n", device.c_str(), context->version().c_str(),
              context->platform().c_str());
  const double n = double(model.vertex_count());
  const auto cpu_fps = [&](std::size_t K) {  // the CPU path's all-threads figure of this run, 0 if none
    for (const auto& c : j["cases"])
      if (c["path"] == "cpu" && c["characters"] == K && c["threads"] == all_threads && c["name"] != "character_f16")
        return c["fps"].get<double>();
    return 0.0;
  };
  for (gl::Synthesis synthesis : {gl::Synthesis::gpu, gl::Synthesis::cpu}) {
    gl::GpuShadeEngine engine(model, {.synthesis = synthesis});
    const double shade_flops_v = engine.shading_flops_per_vertex(phong_brdf(16), true);
    struct Variant {
      std::size_t K;
      bool readback;
    };
    for (const Variant v : {Variant{1, false}, Variant{1, true}, Variant{16, false}, Variant{256, false}}) {
      const std::size_t K = v.K;
      const double secs = K == 256 ? std::max(seconds, 2.0) : seconds;
      const CaseResult r = run_gpu_case(engine, sc, K, secs, true, v.readback);
      const CaseResult u = run_gpu_case(engine, sc, K, secs / 2, false, v.readback);
      const double flops = double(K) * (engine.synthesis_flops() + n * shade_flops_v);
      const double rt_frame = double(K) * rt + 1.0 / r.fps;
      const double cpu = cpu_fps(K);
      const std::string name = v.readback ? "character_readback" : K == 1 ? "character" : "crowd_" + std::to_string(K);
      nlohmann::json cj = {{"name", name},
                           {"characters", K},
                           {"path", "gpu"},
                           {"synthesis", gl::synthesis_name(synthesis)},
                           {"device", device},
                           {"threads", all_threads},
                           {"frames", r.frames},
                           {"fps", r.fps},
                           {"vertex_shades_per_s", r.fps * n * double(K)},
                           {"flops_per_frame", flops},
                           {"achieved_gflops", flops * r.fps / 1e9},
                           {"speedup_vs_raytrace", rt_frame * r.fps},
                           {"unshadowed_fps", u.fps},
                           {"cost_over_unshadowed", u.fps / r.fps}};
      if (cpu > 0) cj["speedup_vs_cpu"] = r.fps / cpu;
      char vs_cpu[64] = "";
      if (cpu > 0) std::snprintf(vs_cpu, sizeof vs_cpu, ", %.3gx the CPU path (all threads)", r.fps / cpu);
      std::printf("gpu %-18s K=%3zu synthesis=%s: %9.1f fps, %.3g vertex-shades/s, %.1f GFLOP/s, %.0fx vs ray "
                  "tracing, %.2fx the unshadowed cost%s\n",
                  name.c_str(), K, gl::synthesis_name(synthesis), r.fps, r.fps * n * double(K), flops * r.fps / 1e9,
                  rt_frame * r.fps, u.fps / r.fps, vs_cpu);
      j["cases"].push_back(cj);
    }
  }
}

}  // namespace zhskin::cli::bench
#endif
