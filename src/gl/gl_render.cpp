// OpenGL drawing of a skinned character with per-vertex shades (zhskin/gl/gl_render.hpp):
// skinning in the vertex shader from shader storage buffers, tone mapping in the fragment
// shader, reversed-Z depth, MSAA offscreen targets.
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gl_render.hpp"

#include <epoxy/gl.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "gl_program.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/animation.hpp"

namespace zhskin::gl {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Storage buffer bindings of the vertex shader.
enum Binding : GLuint { kRest = 0, kOffsets = 1, kBones = 2, kWeights = 3, kSkinning = 4, kColours = 5 };

// Linear blend skinning as the CPU Skinner (character.hpp): M = Σ_k w_k S_k, p' = M p.
const char* kVertexShader = R"(#version 450 core
layout(std430, binding = 0) readonly buffer Rest { float rest[]; };          // x y z per vertex
layout(std430, binding = 1) readonly buffer Offsets { uint offsets[]; };     // CSR, vertices + 1
layout(std430, binding = 2) readonly buffer Bones { uint bones[]; };
layout(std430, binding = 3) readonly buffer Weights { float weights[]; };
layout(std430, binding = 4) readonly buffer Skinning { mat4 skinning[]; };   // S_k, world space
layout(std430, binding = 5) readonly buffer Colours { float colours[]; };
uniform mat4 u_view_projection;
uniform int u_colour_stride;
uniform int u_colour_offset;
out vec3 v_colour;
void main() {
  int v = gl_VertexID;
  mat4 M = mat4(0.0);
  for (uint k = offsets[v]; k < offsets[v + 1]; ++k) M += weights[k] * skinning[bones[k]];
  vec4 world = M * vec4(rest[3 * v], rest[3 * v + 1], rest[3 * v + 2], 1.0);
  int c = u_colour_offset + v * u_colour_stride;
  v_colour = vec3(colours[c], colours[c + 1], colours[c + 2]);
  gl_Position = u_view_projection * vec4(world.xyz, 1.0);
}
)";

// image.hpp's tonemap_rgb (exposure, Reinhard x/(1+x), sRGB) or a plain clamp.
const char* kFragmentShader = R"(#version 450 core
in vec3 v_colour;
uniform float u_exposure;
out vec4 frag_colour;
float srgb(float v) {
  v = clamp(v, 0.0, 1.0);
  return v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
}
void main() {
  vec3 c = v_colour;
  if (u_exposure > 0.0) {
    vec3 x = max(c * u_exposure, vec3(0.0));
    x = x / (1.0 + x);
    c = vec3(srgb(x.r), srgb(x.g), srgb(x.b));
  }
  frag_colour = vec4(clamp(c, 0.0, 1.0), 1.0);
}
)";

void check_gl(const char* what) { check_gl_error(what, ""); }

GLuint link_program() {
  return detail::build_program({{GL_VERTEX_SHADER, kVertexShader}, {GL_FRAGMENT_SHADER, kFragmentShader}}, "renderer");
}

template <class T>
GLuint make_buffer(const std::vector<T>& data, GLbitfield flags = 0) {
  GLuint b = 0;
  glCreateBuffers(1, &b);
  // An empty vector still gets a (4-byte) store so binding it is valid.
  const std::size_t bytes = std::max<std::size_t>(4, data.size() * sizeof(T));
  glNamedBufferStorage(b, GLsizeiptr(bytes), nullptr, flags | GL_DYNAMIC_STORAGE_BIT);
  if (!data.empty()) glNamedBufferSubData(b, 0, GLsizeiptr(data.size() * sizeof(T)), data.data());
  return b;
}

}  // namespace

Eigen::Matrix4f view_matrix(const Camera& camera) {
  const Eigen::Vector3d f = (camera.target - camera.eye).normalized();
  const Eigen::Vector3d r = f.cross(camera.up).normalized();
  const Eigen::Vector3d u = r.cross(f);
  Eigen::Matrix4d V = Eigen::Matrix4d::Identity();
  V.block<1, 3>(0, 0) = r.transpose();
  V.block<1, 3>(1, 0) = u.transpose();
  V.block<1, 3>(2, 0) = -f.transpose();
  V.block<3, 1>(0, 3) = -V.block<3, 3>(0, 0) * camera.eye;
  return V.cast<float>();
}

Eigen::Matrix4f projection_matrix(const Camera& camera, double aspect) {
  // Reversed Z, infinite far, depth in [0, 1] (glClipControl ZERO_TO_ONE): z_ndc = near / depth.
  const double focal = 1.0 / std::tan(0.5 * camera.fov_y_degrees * kPi / 180);
  Eigen::Matrix4d P = Eigen::Matrix4d::Zero();
  P(0, 0) = focal / aspect;
  P(1, 1) = focal;
  P(2, 3) = camera.near_plane;
  P(3, 2) = -1;
  return P.cast<float>();
}

CharacterDraw::CharacterDraw(const Character& c) {
  c.validate("character");
  if (c.triangles.empty()) fail("character has no triangles to draw");
  vertex_count_ = c.vertex_count();
  bone_count_ = c.bones.size();
  index_count_ = c.triangles.size();
  std::vector<float> rest(vertex_count_ * 3);
  for (std::size_t v = 0; v < vertex_count_; ++v)
    for (int k = 0; k < 3; ++k) rest[3 * v + k] = c.rest_positions[v][k];
  program_ = link_program();
  rest_ = make_buffer(rest);
  offsets_ = make_buffer(c.weights.offsets);
  bones_ = make_buffer(c.weights.bones);
  weights_ = make_buffer(c.weights.values);
  indices_ = make_buffer(c.triangles);
  skinning_ = make_buffer(std::vector<float>(std::max<std::size_t>(1, bone_count_) * 16, 0.0f));
  colours_ = make_buffer(std::vector<float>(vertex_count_ * 3, 0.0f));
  colour_source_ = colours_;
  glCreateVertexArrays(1, &vao_);
  glVertexArrayElementBuffer(vao_, indices_);
  check_gl("CharacterDraw upload");
}

CharacterDraw::~CharacterDraw() {
  const GLuint buffers[] = {rest_, offsets_, bones_, weights_, indices_, skinning_, colours_};
  glDeleteBuffers(GLsizei(std::size(buffers)), buffers);
  glDeleteVertexArrays(1, &vao_);
  glDeleteProgram(program_);
}

void CharacterDraw::set_skinning(const std::vector<Mat4>& skinning) {
  if (skinning.size() != bone_count_)
    fail("renderer: " + std::to_string(skinning.size()) + " skinning matrices for " + std::to_string(bone_count_) +
                 " bones");
  std::vector<float> m(skinning.size() * 16);
  for (std::size_t k = 0; k < skinning.size(); ++k) {
    if (!skinning[k].allFinite()) fail("renderer: skinning matrix " + std::to_string(k) + " is not finite");
    const Eigen::Matrix4f f = skinning[k].cast<float>();  // column-major, as GLSL mat4
    std::memcpy(&m[16 * k], f.data(), 16 * sizeof(float));
  }
  if (!m.empty()) glNamedBufferSubData(skinning_, 0, GLsizeiptr(m.size() * sizeof(float)), m.data());
  have_skinning_ = true;
  check_gl("set_skinning");
}

void CharacterDraw::set_rest_pose(const Character& c) { set_skinning(pose_skinning_matrices(c, rest_pose(c))); }

void CharacterDraw::set_colours(std::span<const Eigen::Vector3f> rgb) {
  if (rgb.size() != vertex_count_)
    fail("renderer: " + std::to_string(rgb.size()) + " colours for " + std::to_string(vertex_count_) + " vertices");
  static_assert(sizeof(Eigen::Vector3f) == 3 * sizeof(float));
  glNamedBufferSubData(colours_, 0, GLsizeiptr(rgb.size() * sizeof(Eigen::Vector3f)), rgb.data());
  colour_source_ = colours_;
  colour_stride_ = 3;
  colour_offset_ = 0;
  have_colours_ = true;
  check_gl("set_colours");
}

void CharacterDraw::use_colour_buffer(unsigned buffer, int stride_floats, std::size_t offset_floats) {
  if (buffer == 0 || !glIsBuffer(buffer)) fail("renderer: the colour buffer is not an OpenGL buffer");
  if (stride_floats < 3) fail("renderer: colour buffer stride must be >= 3 floats");
  GLint64 size = 0;
  glGetNamedBufferParameteri64v(buffer, GL_BUFFER_SIZE, &size);
  const std::size_t need = (offset_floats + (vertex_count_ - 1) * std::size_t(stride_floats) + 3) * sizeof(float);
  if (std::size_t(size) < need)
    fail("renderer: colour buffer holds " + std::to_string(size) + " bytes, " + std::to_string(need) + " needed");
  colour_source_ = buffer;
  colour_stride_ = stride_floats;
  colour_offset_ = offset_floats;
  have_colours_ = true;
}

void CharacterDraw::draw(const Camera& camera, int x, int y, int width, int height, const DrawStyle& style) const {
  if (!have_colours_) fail("renderer: no colours given before draw");
  if (!have_skinning_) fail("renderer: no skinning matrices given before draw");
  if (width <= 0 || height <= 0) fail("renderer: empty viewport");
  const Eigen::Matrix4f vp = projection_matrix(camera, double(width) / height) * view_matrix(camera);
  glViewport(x, y, width, height);
  glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_GREATER);
  glDepthMask(GL_TRUE);
  glDisable(GL_CULL_FACE);
  glDisable(GL_BLEND);
  glEnable(GL_MULTISAMPLE);
  glUseProgram(program_);
  glUniformMatrix4fv(glGetUniformLocation(program_, "u_view_projection"), 1, GL_FALSE, vp.data());
  glUniform1i(glGetUniformLocation(program_, "u_colour_stride"), colour_stride_);
  glUniform1i(glGetUniformLocation(program_, "u_colour_offset"), GLint(colour_offset_));
  glUniform1f(glGetUniformLocation(program_, "u_exposure"), std::max(0.0f, style.exposure));
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kRest, rest_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kOffsets, offsets_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBones, bones_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kWeights, weights_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kSkinning, skinning_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kColours, colour_source_);
  // Colours written by compute shaders must be visible to the vertex shader's reads.
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  glBindVertexArray(vao_);
  glDrawElements(GL_TRIANGLES, GLsizei(index_count_), GL_UNSIGNED_INT, nullptr);
  glBindVertexArray(0);
  glUseProgram(0);
  // Leave the defaults for whoever draws next (e.g. an ImGui overlay).
  glClipControl(GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE);
  glDepthFunc(GL_LESS);
  glDisable(GL_DEPTH_TEST);
  check_gl("CharacterDraw::draw");
}

void clear_for_draw(const Eigen::Vector3f& background) {
  glClearColor(background.x(), background.y(), background.z(), 1.0f);
  glClearDepth(0.0);  // reversed Z: 0 is infinitely far
  glDepthMask(GL_TRUE);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glClearDepth(1.0);
}

OffscreenTarget::OffscreenTarget(int width, int height, int samples) : width_(width), height_(height) {
  GLint max_size = 0, max_samples = 1;
  glGetIntegerv(GL_MAX_RENDERBUFFER_SIZE, &max_size);
  glGetIntegerv(GL_MAX_SAMPLES, &max_samples);
  if (width <= 0 || height <= 0 || width > max_size || height > max_size)
    fail("image size " + std::to_string(width) + "x" + std::to_string(height) + " outside 1.." +
                 std::to_string(max_size));
  samples_ = std::clamp(samples, 1, std::max(1, max_samples));
  glCreateFramebuffers(1, &fbo_);
  glCreateRenderbuffers(1, &colour_);
  glCreateRenderbuffers(1, &depth_);
  if (samples_ > 1) {
    glNamedRenderbufferStorageMultisample(colour_, samples_, GL_RGBA8, width, height);
    glNamedRenderbufferStorageMultisample(depth_, samples_, GL_DEPTH_COMPONENT32F, width, height);
  } else {
    glNamedRenderbufferStorage(colour_, GL_RGBA8, width, height);
    glNamedRenderbufferStorage(depth_, GL_DEPTH_COMPONENT32F, width, height);
  }
  glNamedFramebufferRenderbuffer(fbo_, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, colour_);
  glNamedFramebufferRenderbuffer(fbo_, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, depth_);
  if (glCheckNamedFramebufferStatus(fbo_, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
    fail("offscreen framebuffer incomplete");
  if (samples_ > 1) {
    glCreateFramebuffers(1, &resolve_fbo_);
    glCreateRenderbuffers(1, &resolve_colour_);
    glNamedRenderbufferStorage(resolve_colour_, GL_RGBA8, width, height);
    glNamedFramebufferRenderbuffer(resolve_fbo_, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, resolve_colour_);
    if (glCheckNamedFramebufferStatus(resolve_fbo_, GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      fail("offscreen resolve framebuffer incomplete");
  }
  check_gl("OffscreenTarget");
}

OffscreenTarget::~OffscreenTarget() {
  const GLuint fbos[] = {fbo_, resolve_fbo_};
  const GLuint rbs[] = {colour_, depth_, resolve_colour_};
  glDeleteFramebuffers(2, fbos);
  glDeleteRenderbuffers(3, rbs);
}

void OffscreenTarget::begin(const Eigen::Vector3f& background) {
  glBindFramebuffer(GL_FRAMEBUFFER, fbo_);
  glViewport(0, 0, width_, height_);
  clear_for_draw(background);
}

ImageRGB8 OffscreenTarget::read() const {
  GLuint from = fbo_;
  if (samples_ > 1) {
    glBlitNamedFramebuffer(fbo_, resolve_fbo_, 0, 0, width_, height_, 0, 0, width_, height_, GL_COLOR_BUFFER_BIT,
                           GL_NEAREST);
    from = resolve_fbo_;
  }
  std::vector<std::uint8_t> rgba(std::size_t(width_) * height_ * 4);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, from);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, width_, height_, GL_RGBA, GL_UNSIGNED_BYTE, rgba.data());
  glBindFramebuffer(GL_READ_FRAMEBUFFER, 0);
  check_gl("OffscreenTarget::read");
  ImageRGB8 img(width_, height_);
  for (int y = 0; y < height_; ++y)  // GL rows start at the bottom
    for (int x = 0; x < width_; ++x) {
      const std::uint8_t* p = &rgba[(std::size_t(height_ - 1 - y) * width_ + x) * 4];
      img.set(x, y, p[0], p[1], p[2]);
    }
  return img;
}

ImageRGB8 render_image(const CharacterDraw& draw, OffscreenTarget& target, const Camera& camera,
                       const DrawStyle& style, const Eigen::Vector3f& background) {
  target.begin(background);
  draw.draw(camera, 0, 0, target.width(), target.height(), style);
  ImageRGB8 img = target.read();
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  return img;
}

}  // namespace zhskin::gl
