// The GPU shading path (METHOD.md §5 steps 0-5 and §6) in OpenGL 4.5 compute shaders: the same
// shade as shade_fast.hpp's ShadeEngine (the CPU fast path), to float rounding, with the
// results left in GL buffer objects so that a renderer can draw them without a read-back.
// docs/gpu.md states the passes, the buffer layouts and the measured figures.
//
// Per frame (K characters of one model, K = 1 for shade()):
//   step 0  skinning pass: one invocation per (character, vertex): M = Σ_k w_k S_k,
//           p' = M p, n' = sign(det A) cof(A) n / |.|, t' Gram-Schmidt, b = n × t (the CPU
//           Skinner's formulas, including its collapsed-blend repair).
//   step 1  either on the CPU (PoseModel::synthesize_unchecked, then one upload of n × d floats
//           per character: what the paper did) or on the GPU, fused into the shading pass
//           (params = Σ_{j ∈ J_p} f_j X_p[j] over the model's CSR rows, kept in a GPU buffer).
//   steps 2-5 and §6  shading pass: reflection frame R_r (view-dependent modes), v* = Σ_x
//           zh_to_sh(R a_x, g^x), t = M v* (the 44-entry block operator), shade_c = t · D(Q) L_c
//           through the zonal factorisation of the lighting (15 rotated fixed axes), plus the
//           translucency back term; nothing is clamped.
//   lit     FastShadeFrame::lit (shade_fast.hpp, docs/lighting.md §8): sh shades as above with
//           the map's SH; lights and hybrid run steps 2-5 with the residual's SH, then in the same
//           pass the CPU path's lit terms: hybrid P(Rᵀa) ⊙ clamp(S(v)/S(1), 0, 1) (P bilinear in
//           the prefiltered residual, S(1) on step 5's axes), and per light piece V_j E ρ(ω·a)
//           with ρ exact, V_j the caller's (clamped) or the SH visibility at ω_j. Uploaded: the
//           lights and pieces with the per-frame constants; the caller's light visibility per
//           frame; the prefiltered tables (the whole Phong chain, or the one table) once, and again
//           only when their storage (data pointer or size) changes (reload_lit_tables() after
//           rewriting one in place).
//
// Buffers for a renderer (std430 arrays of vec4, one entry per (character k, vertex v) at index
// k × vertex_count() + v, welded vertex order, world space):
//   positions_buffer()  (p.x, p.y, p.z, 1)
//   normals_buffer()    (n.x, n.y, n.z, 0)   unit
//   tangents_buffer()   (t.x, t.y, t.z, 0)   unit, ⟂ n (b = n × t)
//   shades_buffer()     (r, g, b, 1)         the shade, NOT clamped (clamp or tone-map to draw)
//   index_buffer()      the character's triangles, 3 × uint32 per triangle (GL_ELEMENT_ARRAY_BUFFER)
// Each shade call ends with glMemoryBarrier(vertex attribute | element | storage | buffer update
// bits), so draws or reads issued after it see the results. The buffer names are fixed for the
// engine's life (a larger crowd reallocates their storage under the same names, so a VAO built on
// them stays valid). GL state a shade call changes: the GL_SHADER_STORAGE_BUFFER indexed bindings
// 0-16 (left bound to the engine's buffers) and the current program (left 0).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/shade_fast.hpp"

namespace zhskin::gl {

// Where step 1 (lobe synthesis from the pose features) runs.
enum class Synthesis {
  gpu,  // in the shading pass, from the model's coefficients held in a GPU buffer
  cpu,  // on the CPU, uploaded each frame (the paper's split): PoseModel::synthesize_unchecked for
        // one character, ShadeEngine::synthesize_crowd (threaded mat-mat) for a crowd
};
const char* synthesis_name(Synthesis s);  // "gpu" / "cpu"

struct GpuShadeOptions {
  Synthesis synthesis = Synthesis::gpu;
};

// Needs a current OpenGL 4.5 context on the calling thread (HeadlessContext, or the viewer's
// window) for its whole life, including the destructor. Keeps the PoseModel and the Character by
// pointer: they must outlive the engine, unchanged. Not thread-safe.
class GpuShadeEngine {
 public:
  // Shades model.character. Throws Error for an invalid model, no current OpenGL 4.5 context,
  // or a shader that does not compile (with the driver's log).
  explicit GpuShadeEngine(const PoseModel& model, GpuShadeOptions options = {});
  // Skins `character` and shades it with `model` (e.g. a character file loaded beside a model
  // file). Throws Error when the model does not match the character (vertex, joint or bone
  // counts, feature joints), besides the errors above.
  GpuShadeEngine(const Character& character, const PoseModel& model, GpuShadeOptions options = {});
  ~GpuShadeEngine();
  GpuShadeEngine(const GpuShadeEngine&) = delete;
  GpuShadeEngine& operator=(const GpuShadeEngine&) = delete;

  std::size_t vertex_count() const;
  std::size_t feature_count() const;
  std::size_t characters() const;  // K of the last shade call (0 before the first)
  const GpuShadeOptions& options() const;
  const PoseModel& model() const;
  const Character& character() const;

  // Steps 0-5 for one pose (empty = rest pose); features empty = pose_features(pose). Results
  // stay on the GPU (the buffers below, K = 1). Same errors as ShadeEngine::shade: a pose
  // with the wrong joint count or non-finite values, features of the wrong length or
  // non-finite, non-finite lighting or eye, a null brdf; for frame.lit the CPU path's
  // (no environment, no or two prefiltered tables for hybrid, a light visibility of the wrong
  // length, a kernel BRDF, over kMaxFastLights lights or kMaxFastLightPieces pieces, non-finite
  // lights), and a prefiltered chain larger than the device's shader storage block size.
  void shade(const Pose& pose, std::span<const double> features, const FastShadeFrame& frame);
  // The same, then reads the shades back (rgb resized to vertex_count()).
  void shade(const Pose& pose, std::span<const double> features, const FastShadeFrame& frame,
             std::vector<Eigen::Vector3f>& rgb);

  // A crowd of K = poses.size() >= 1 characters of this model, each in its own pose, in one
  // skinning and one shading dispatch; features empty or K vectors (empty entries =
  // pose_features). Same errors as shade().
  void shade_crowd(std::span<const Pose> poses, std::span<const std::vector<double>> features,
                   const FastShadeFrame& frame);

  // Read-backs of the last shade call (character k < characters()); they wait for the GPU.
  void read_shades(std::vector<Eigen::Vector3f>& rgb, std::size_t k = 0) const;
  // The skinned mesh of character k as the GPU computed it (SkinnedMesh's SoA layout).
  void read_skinned(SkinnedMesh& mesh, std::size_t k = 0) const;

  // Blocks until the GPU has finished the last shade call (for timing).
  void finish() const;

  // The next lit hybrid frame uploads its prefiltered tables again (after the caller rewrote a
  // chain's or table's texels in place, under the same storage).
  void reload_lit_tables();

  // GL buffer object names (GLuint), layouts in the header comment.
  unsigned positions_buffer() const;
  unsigned normals_buffer() const;
  unsigned tangents_buffer() const;
  unsigned shades_buffer() const;
  unsigned index_buffer() const;

  // Floating-point work per frame and character: ShadeEngine's counts (same passes).
  double synthesis_flops() const;
  double shading_flops_per_vertex(const Brdf& brdf, bool shadows = true) const;

 private:
  struct State;
  std::unique_ptr<State> s_;
};

}  // namespace zhskin::gl
