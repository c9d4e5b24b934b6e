// Shadow maps for the dominant lights (zhskin/gl/shadow_map.hpp, docs/lighting.md "Light
// visibility"): one orthographic depth pass per light into a layer of a depth texture array,
// then one compute dispatch that looks every vertex up (slope-scaled bias, PCF).
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/shadow_map.hpp"

#include <epoxy/gl.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <string>

#include "gl_program.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/sh.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin::gl {
namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

// Storage buffer bindings (both programs).
enum Binding : GLuint { kPositions = 0, kNormals = 1, kLights = 2, kVisibility = 3 };

// Per light, std430: the map's axes t, b (with the square's centre in w) and ω (with the
// depth origin w_max), then the square's side s, the depth range Δw and the texel size.
struct LightParams {
  float t[4], b[4], w[4], s[4];
};

// Depth along -ω in [0, 1] (glClipControl ZERO_TO_ONE): z = (w_max - ω·p) / Δw, 0 nearest
// the light.
const char* kDepthVertex = R"(#version 450 core
layout(std430, binding = 0) readonly buffer Positions { float pos[]; };
struct Light { vec4 t; vec4 b; vec4 w; vec4 s; };
layout(std430, binding = 2) readonly buffer Lights { Light lights[]; };
uniform int u_light;
void main() {
  int v = gl_VertexID;
  vec3 p = vec3(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]);
  Light L = lights[u_light];
  gl_Position = vec4((dot(L.t.xyz, p) - L.t.w) * 2.0 / L.s.x, (dot(L.b.xyz, p) - L.b.w) * 2.0 / L.s.x,
                     (L.w.w - dot(L.w.xyz, p)) / L.s.y, 1.0);
}
)";

const char* kDepthFragment = R"(#version 450 core
void main() {}
)";

const char* kLookup = R"(#version 450 core
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer Positions { float pos[]; };
layout(std430, binding = 1) readonly buffer Normals { float nrm[]; };
struct Light { vec4 t; vec4 b; vec4 w; vec4 s; };
layout(std430, binding = 2) readonly buffer Lights { Light lights[]; };
layout(std430, binding = 3) writeonly buffer Visibility { float vis[]; };
layout(binding = 0) uniform sampler2DArray u_depth;
uniform uint u_count;
uniform int u_lights, u_resolution, u_radius;
uniform float u_bias, u_slope_bias, u_max_slope, u_normal_offset;
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= u_count) return;
  vec3 p = vec3(pos[3 * i], pos[3 * i + 1], pos[3 * i + 2]);
  vec3 n = normalize(vec3(nrm[3 * i], nrm[3 * i + 1], nrm[3 * i + 2]));
  for (int j = 0; j < u_lights; ++j) {
    Light L = lights[j];
    float ndl = dot(n, L.w.xyz), V = 0.0;
    if (ndl > 0.0) {
      float texel = L.s.z;
      vec3 q = p + n * (u_normal_offset * texel);
      vec2 uv = (vec2(dot(L.t.xyz, q) - L.t.w, dot(L.b.xyz, q) - L.b.w) / L.s.x + 0.5) * float(u_resolution);
      float zr = (L.w.w - dot(L.w.xyz, q)) / L.s.y;
      float slope = min(sqrt(max(0.0, 1.0 - ndl * ndl)) / ndl, u_max_slope);
      float bias = (u_bias + u_slope_bias * slope) * texel / L.s.y;
      ivec2 c = ivec2(floor(uv));
      int lit = 0, taps = 0;
      for (int dy = -u_radius; dy <= u_radius; ++dy)
        for (int dx = -u_radius; dx <= u_radius; ++dx) {
          ivec2 x = c + ivec2(dx, dy);
          ++taps;
          if (any(lessThan(x, ivec2(0))) || any(greaterThanEqual(x, ivec2(u_resolution)))) { ++lit; continue; }
          if (zr - bias <= texelFetch(u_depth, ivec3(x, j), 0).r) ++lit;
        }
      V = float(lit) / float(taps);
    }
    vis[i * uint(u_lights) + uint(j)] = V;
  }
}
)";

void check_gl(const char* what) { check_gl_error(what, "shadow maps: "); }

// A buffer holding at least `bytes`, (re)allocated when it is smaller.
void reserve(GLuint buffer, std::size_t bytes, std::size_t& capacity) {
  if (bytes <= capacity) return;
  capacity = std::max<std::size_t>(bytes, 16);
  glNamedBufferData(buffer, GLsizeiptr(capacity), nullptr, GL_DYNAMIC_DRAW);
}

// The map of one light fitted to the mesh: axes from frame_from_z(ω), a square of side s
// around the mesh's extent across ω with `margin` texels of border, depth over its extent
// along ω (widened by 0.1 % so that no vertex sits on a clip plane).
LightParams fit_light(const SkinnedMesh& mesh, const Vec3& omega, const ShadowMapSettings& st) {
  const Mat3 F = frame_from_z(omega);
  const Eigen::Vector3f t = F.col(0).cast<float>(), b = F.col(1).cast<float>(), w = F.col(2).cast<float>();
  double lo[3] = {1e300, 1e300, 1e300}, hi[3] = {-1e300, -1e300, -1e300};
  for (std::size_t i = 0; i < mesh.count; ++i) {
    const Eigen::Vector3f p = mesh.position(i);
    const double c[3] = {t.dot(p), b.dot(p), w.dot(p)};
    for (int k = 0; k < 3; ++k) lo[k] = std::min(lo[k], c[k]), hi[k] = std::max(hi[k], c[k]);
  }
  const double extent = std::max({hi[0] - lo[0], hi[1] - lo[1], 1e-6 * (1 + std::abs(lo[0]) + std::abs(lo[1]))});
  const double side = extent * st.resolution / std::max(1, st.resolution - 2 * st.margin_texels);
  const double depth = std::max(hi[2] - lo[2], 1e-6 * (1 + std::abs(lo[2]))), pad = 1e-3 * depth;
  LightParams L{};
  for (int k = 0; k < 3; ++k) L.t[k] = t[k], L.b[k] = b[k], L.w[k] = w[k];
  L.t[3] = float(0.5 * (lo[0] + hi[0]));
  L.b[3] = float(0.5 * (lo[1] + hi[1]));
  L.w[3] = float(hi[2] + pad);
  L.s[0] = float(side);
  L.s[1] = float(depth + 2 * pad);
  L.s[2] = float(side / st.resolution);
  return L;
}

void check_settings(const ShadowMapSettings& s) {
  if (s.resolution < 16 || s.resolution > 8192) fail("shadow maps: resolution must be in 16..8192");
  if (s.pcf_radius < 0 || s.pcf_radius > 4) fail("shadow maps: PCF radius must be in 0..4");
  for (const auto& [v, name] : {std::pair{s.bias, "bias"}, {s.slope_bias, "slope bias"}, {s.max_slope, "max slope"},
                                {s.normal_offset, "normal offset"}})
    if (!(v >= 0) || !std::isfinite(v)) fail(std::string("shadow maps: ") + name + " must be finite and >= 0");
  if (s.margin_texels < 0 || 2 * s.margin_texels >= s.resolution)
    fail("shadow maps: margin must be >= 0 and under half the resolution");
}

}  // namespace

ShadowMaps::ShadowMaps(const ShadowMapSettings& settings) : settings_(settings) {
  check_settings(settings);
  GLint max_size = 0;
  glGetIntegerv(GL_MAX_TEXTURE_SIZE, &max_size);
  if (settings.resolution > max_size)
    fail("shadow maps: resolution " + std::to_string(settings.resolution) + " over the driver's " +
         std::to_string(max_size));
  depth_program_ = detail::build_program({{GL_VERTEX_SHADER, kDepthVertex}, {GL_FRAGMENT_SHADER, kDepthFragment}},
                                         "shadow map depth");
  try {
    lookup_program_ = detail::build_program({{GL_COMPUTE_SHADER, kLookup}}, "shadow map lookup");
  } catch (...) {
    glDeleteProgram(depth_program_);
    throw;
  }
  GLuint b[5];
  glCreateBuffers(5, b);
  positions_ = b[0], normals_ = b[1], indices_ = b[2], params_ = b[3], output_ = b[4];
  glCreateVertexArrays(1, &vao_);
  glCreateFramebuffers(1, &fbo_);
  glNamedFramebufferDrawBuffer(fbo_, GL_NONE);
  glNamedFramebufferReadBuffer(fbo_, GL_NONE);
  check_gl("ShadowMaps");
}

ShadowMaps::~ShadowMaps() {
  const GLuint buffers[] = {positions_, normals_, indices_, params_, output_};
  glDeleteBuffers(GLsizei(std::size(buffers)), buffers);
  glDeleteVertexArrays(1, &vao_);
  glDeleteFramebuffers(1, &fbo_);
  if (depth_) glDeleteTextures(1, &depth_);
  glDeleteProgram(depth_program_);
  glDeleteProgram(lookup_program_);
}

void ShadowMaps::ensure_maps(std::size_t lights) {
  if (lights <= layers_) return;
  if (depth_) glDeleteTextures(1, &depth_);
  glCreateTextures(GL_TEXTURE_2D_ARRAY, 1, &depth_);
  glTextureStorage3D(depth_, 1, GL_DEPTH_COMPONENT32F, settings_.resolution, settings_.resolution, GLsizei(lights));
  glTextureParameteri(depth_, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
  glTextureParameteri(depth_, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  glTextureParameteri(depth_, GL_TEXTURE_COMPARE_MODE, GL_NONE);
  layers_ = lights;
  check_gl("shadow map textures");
}

void ShadowMaps::upload(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles) {
  const std::size_t n = mesh.count;
  std::vector<float> p(3 * n), nrm(3 * n);
  for (std::size_t i = 0; i < n; ++i) {
    p[3 * i] = mesh.px[i], p[3 * i + 1] = mesh.py[i], p[3 * i + 2] = mesh.pz[i];
    nrm[3 * i] = mesh.nx[i], nrm[3 * i + 1] = mesh.ny[i], nrm[3 * i + 2] = mesh.nz[i];
  }
  const std::size_t bytes = p.size() * sizeof(float);
  if (bytes > vertex_capacity_) {  // the two buffers grow together
    vertex_capacity_ = std::max<std::size_t>(bytes, 16);
    glNamedBufferData(positions_, GLsizeiptr(vertex_capacity_), nullptr, GL_DYNAMIC_DRAW);
    glNamedBufferData(normals_, GLsizeiptr(vertex_capacity_), nullptr, GL_DYNAMIC_DRAW);
  }
  if (!p.empty()) {
    glNamedBufferSubData(positions_, 0, GLsizeiptr(p.size() * sizeof(float)), p.data());
    glNamedBufferSubData(normals_, 0, GLsizeiptr(nrm.size() * sizeof(float)), nrm.data());
  }
  if (triangles != triangles_) {
    glNamedBufferData(indices_, GLsizeiptr(std::max<std::size_t>(16, triangles.size() * 4)), nullptr, GL_STATIC_DRAW);
    if (!triangles.empty()) glNamedBufferSubData(indices_, 0, GLsizeiptr(triangles.size() * 4), triangles.data());
    glVertexArrayElementBuffer(vao_, indices_);
    triangles_ = triangles;
  }
}

void ShadowMaps::compute(const SkinnedMesh& mesh, const std::vector<std::uint32_t>& triangles,
                         const std::vector<EnvironmentLight>& lights, std::vector<float>& visibility) {
  const std::size_t n = mesh.count, K = lights.size();
  for (const auto* a : {&mesh.px, &mesh.py, &mesh.pz, &mesh.nx, &mesh.ny, &mesh.nz})
    if (a->size() != n) fail("shadow maps: skinned mesh arrays disagree with its vertex count");
  if (triangles.size() % 3 != 0) fail("shadow maps: triangle index count is not a multiple of 3");
  for (std::uint32_t v : triangles)
    if (v >= n) fail("shadow maps: triangle index " + std::to_string(v) + " out of range (" + std::to_string(n) +
                     " vertices)");
  for (std::size_t i = 0; i < n; ++i)
    if (!mesh.position(i).allFinite()) fail("shadow maps: vertex " + std::to_string(i) + " is not finite");
  for (std::size_t j = 0; j < K; ++j)
    if (!lights[j].direction.allFinite() || !(lights[j].direction.norm() > 0))
      fail("shadow maps: light " + std::to_string(j) + " has no direction");
  visibility.assign(n * K, 0.0f);
  texel_size.assign(K, 0.0);
  render_ms = lookup_ms = 0;
  if (n == 0 || K == 0) return;

  auto t0 = Clock::now();
  upload(mesh, triangles);
  ensure_maps(K);
  std::vector<LightParams> params(K);
  for (std::size_t j = 0; j < K; ++j) {
    params[j] = fit_light(mesh, lights[j].direction.normalized(), settings_);
    texel_size[j] = params[j].s[2];
  }
  glNamedBufferData(params_, GLsizeiptr(K * sizeof(LightParams)), params.data(), GL_DYNAMIC_DRAW);

  GLint fbo_before = 0, viewport[4];
  glGetIntegerv(GL_DRAW_FRAMEBUFFER_BINDING, &fbo_before);
  glGetIntegerv(GL_VIEWPORT, viewport);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, fbo_);
  glViewport(0, 0, settings_.resolution, settings_.resolution);
  glClipControl(GL_LOWER_LEFT, GL_ZERO_TO_ONE);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glDepthMask(GL_TRUE);
  glDisable(GL_CULL_FACE);
  glDisable(GL_MULTISAMPLE);
  glUseProgram(depth_program_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kPositions, positions_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kLights, params_);
  glBindVertexArray(vao_);
  const GLint light_location = glGetUniformLocation(depth_program_, "u_light");
  for (std::size_t j = 0; j < K; ++j) {
    glNamedFramebufferTextureLayer(fbo_, GL_DEPTH_ATTACHMENT, depth_, 0, GLint(j));
    if (glCheckNamedFramebufferStatus(fbo_, GL_DRAW_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
      fail("shadow maps: depth framebuffer incomplete");
    const float far = 1.0f;
    glClearNamedFramebufferfv(fbo_, GL_DEPTH, 0, &far);
    glUniform1i(light_location, GLint(j));
    glDrawElements(GL_TRIANGLES, GLsizei(triangles.size()), GL_UNSIGNED_INT, nullptr);
  }
  glBindVertexArray(0);
  glClipControl(GL_LOWER_LEFT, GL_NEGATIVE_ONE_TO_ONE);
  glDisable(GL_DEPTH_TEST);
  glEnable(GL_MULTISAMPLE);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, GLuint(fbo_before));
  glViewport(viewport[0], viewport[1], viewport[2], viewport[3]);
  glFinish();
  check_gl("shadow map depth passes");
  render_ms = ms_since(t0);

  t0 = Clock::now();
  reserve(output_, n * K * sizeof(float), output_capacity_);
  glUseProgram(lookup_program_);
  const auto loc = [&](const char* name) { return glGetUniformLocation(lookup_program_, name); };
  glUniform1ui(loc("u_count"), GLuint(n));
  glUniform1i(loc("u_lights"), GLint(K));
  glUniform1i(loc("u_resolution"), settings_.resolution);
  glUniform1i(loc("u_radius"), settings_.pcf_radius);
  glUniform1f(loc("u_bias"), settings_.bias);
  glUniform1f(loc("u_slope_bias"), settings_.slope_bias);
  glUniform1f(loc("u_max_slope"), settings_.max_slope);
  glUniform1f(loc("u_normal_offset"), settings_.normal_offset);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kNormals, normals_);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kVisibility, output_);
  glBindTextureUnit(0, depth_);
  glDispatchCompute(GLuint((n + 63) / 64), 1, 1);
  glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);
  glGetNamedBufferSubData(output_, 0, GLsizeiptr(n * K * sizeof(float)), visibility.data());
  glBindTextureUnit(0, 0);
  glUseProgram(0);
  check_gl("shadow map lookup");
  lookup_ms = ms_since(t0);
}

}  // namespace zhskin::gl
