// OpenGL drawing of a skinned character with per-vertex shades (docs/rendering.md).
//
// The GPU holds the character once: bind-pose positions and normals, the CSR skin weights
// of character.hpp (any number of influences) and the triangles. Per frame it takes the bone
// skinning matrices S_k (pose_skinning_matrices) and one linear RGB colour per vertex (the
// METHOD.md §5 shade), either uploaded from the CPU (ShadeEngine) or read from any other
// shader storage buffer (the GPU compute shading), so either source plugs in. The vertex
// shader skins as the CPU Skinner does (character.hpp): M = Σ_k w_k S_k, p' = M p.
// The fragment shader tone maps as image.hpp's tonemap_rgb (exposure, Reinhard, sRGB) or,
// with exposure 0, writes the colour clamped to [0, 1] as software_render.hpp's software rasteriser.
// Projection: software_render.hpp's Camera (look-at, vertical field of view, aspect = width/height),
// reversed-Z float depth with an infinite far plane; both faces drawn.
//
// Every call needs the OpenGL 4.5 context it was created in to be current (a
// HeadlessContext, or a window's context in the viewer).
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <vector>

#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/software_render.hpp"

namespace zhskin::gl {

struct DrawStyle {
  // > 0: tonemap_rgb(colour, exposure) per fragment (image.hpp); 0: colour clamped to [0, 1],
  // written without a curve (as draw_mesh).
  float exposure = 0;
};

// Column-major 4x4 matrices for OpenGL: the view and (reversed-Z, infinite far) projection
// of a camera at this aspect; clip = projection · view · world.
Eigen::Matrix4f view_matrix(const Camera& camera);
Eigen::Matrix4f projection_matrix(const Camera& camera, double aspect);

class CharacterDraw {
 public:
  // Uploads the character (validated: Error naming the problem). Throws Error when the
  // shaders fail to compile (message with the driver's log).
  explicit CharacterDraw(const Character& c);
  ~CharacterDraw();
  CharacterDraw(const CharacterDraw&) = delete;
  CharacterDraw& operator=(const CharacterDraw&) = delete;

  std::size_t vertex_count() const { return vertex_count_; }
  std::size_t bone_count() const { return bone_count_; }

  // One skinning matrix per bone (S_k = G_joint(k) · inverse_bind_k, world space).
  void set_skinning(const std::vector<Mat4>& skinning);
  // The rest pose: pose_skinning_matrices of rest_pose.
  void set_rest_pose(const Character& c);

  // Linear RGB per vertex (welded order), into the renderer's own buffer; makes it the source.
  void set_colours(std::span<const Eigen::Vector3f> rgb);
  // An external shader storage buffer as the colour source: vertex v's RGB are the floats
  // [offset + v·stride, +3). stride >= 3 (e.g. 4 for vec4 buffers). The buffer must hold
  // vertex_count() entries and outlive its use. set_colours switches back.
  void use_colour_buffer(unsigned buffer, int stride_floats = 4, std::size_t offset_floats = 0);

  // Draws into the bound framebuffer, viewport (x, y, width, height) in pixels from the
  // lower left, with depth testing (the caller clears). Throws Error when no colours or
  // skinning were given.
  void draw(const Camera& camera, int x, int y, int width, int height, const DrawStyle& style) const;

 private:
  std::size_t vertex_count_ = 0, bone_count_ = 0, index_count_ = 0;
  unsigned program_ = 0, vao_ = 0;
  unsigned rest_ = 0, offsets_ = 0, bones_ = 0, weights_ = 0, indices_ = 0, skinning_ = 0, colours_ = 0;
  unsigned colour_source_ = 0;
  int colour_stride_ = 3;
  std::size_t colour_offset_ = 0;
  bool have_colours_ = false, have_skinning_ = false;
};

// Clears the bound framebuffer's colour to `background` and its depth to the reversed-Z far
// value (0), as CharacterDraw::draw expects.
void clear_for_draw(const Eigen::Vector3f& background);

// An offscreen framebuffer of width × height with `samples` MSAA samples (1: none; clamped
// to GL_MAX_SAMPLES), colour RGBA8 and float depth, resolved on read-back.
class OffscreenTarget {
 public:
  OffscreenTarget(int width, int height, int samples = 4);
  ~OffscreenTarget();
  OffscreenTarget(const OffscreenTarget&) = delete;
  OffscreenTarget& operator=(const OffscreenTarget&) = delete;

  int width() const { return width_; }
  int height() const { return height_; }
  int samples() const { return samples_; }
  // Binds the framebuffer and clears it to `background` (written as is, 8-bit).
  void begin(const Eigen::Vector3f& background);
  // Resolves and reads back (top row first).
  ImageRGB8 read() const;

 private:
  int width_ = 0, height_ = 0, samples_ = 1;
  unsigned fbo_ = 0, colour_ = 0, depth_ = 0, resolve_fbo_ = 0, resolve_colour_ = 0;
};

// One picture: target.begin(background), draw over the whole target, read back.
ImageRGB8 render_image(const CharacterDraw& draw, OffscreenTarget& target, const Camera& camera,
                       const DrawStyle& style, const Eigen::Vector3f& background = Eigen::Vector3f(1, 1, 1));

}  // namespace zhskin::gl
