// GpuShadeEngine (zhskin/gl/gpu_shade.hpp): the buffers, the two compute programs and the per-frame
// uploads and dispatches of the GPU shading path. docs/gpu.md describes it.
#include "zhskin/gl/gpu_shade.hpp"

#include <epoxy/gl.h>

#include <algorithm>
#include <cstring>

#include "gl_program.hpp"
#include "gpu_shade_detail.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/pose_features.hpp"

namespace zhskin::gl {

using namespace detail;

const char* synthesis_name(Synthesis s) { return s == Synthesis::gpu ? "gpu" : "cpu"; }

namespace {

constexpr int kMaxParams = 21;  // the shader's P[] (d <= 19 for 3 lobes, kUnitXYZ)

GLuint compile_program(const std::string& source, const char* what) {
  return build_program({{GL_COMPUTE_SHADER, source.c_str()}}, std::string("gpu shade: the ") + what);
}

// A buffer of `bytes` (at least 16) holding `data` (may be null), reallocated in place.
void buffer_data(GLuint buffer, std::size_t bytes, const void* data, GLenum usage) {
  glNamedBufferData(buffer, GLsizeiptr(std::max<std::size_t>(bytes, 16)), nullptr, usage);
  if (data && bytes) glNamedBufferSubData(buffer, 0, GLsizeiptr(bytes), data);
}

void check_model_matches(const Character& c, const PoseModel& m) {
  const auto mismatch = [&](const std::string& what, std::size_t a, std::size_t b) {
    fail("gpu shade: the model does not match the character '" + c.name + "': " + what + " " +
                 std::to_string(b) + " in the model, " + std::to_string(a) + " in the character");
  };
  if (c.vertex_count() != m.vertex_count()) mismatch("vertex count", c.vertex_count(), m.vertex_count());
  if (c.joints.size() != m.character.joints.size()) mismatch("joint count", c.joints.size(), m.character.joints.size());
  if (c.bones.size() != m.character.bones.size()) mismatch("bone count", c.bones.size(), m.character.bones.size());
  for (int j : m.feature_spec.joints)
    if (j < 0 || std::size_t(j) >= c.joints.size())
      fail("gpu shade: the model's feature joint " + std::to_string(j) + " is not a joint of the character '" +
                   c.name + "'");
}

}  // namespace

struct GpuShadeEngine::State {
  const PoseModel* model = nullptr;
  const Character* character = nullptr;
  GpuShadeOptions options;
  std::size_t n = 0, n_padded = 0, K = 0, capacity_K = 0;
  std::size_t coefficient_bytes = 0;  // step 1's GPU buffers (block layout)
  int d = 0;
  GLuint skin_program = 0, shade_program = 0;
  // Per (character, vertex) outputs and inputs.
  GLuint positions = 0, normals = 0, tangents = 0, bitangents = 0, shades = 0;
  GLuint params = 0, features = 0, matrices = 0, consts = 0;
  // The lit modes: the prefiltered residual's tables (uploaded once per chain or table: `uploaded`
  // is what the buffer holds, `uploaded_at` each table's first float) and the caller's light
  // visibility (per frame).
  GLuint lit_tables = 0, light_visibility = 0;
  LitTables lit;
  std::vector<std::span<const float>> uploaded;
  std::vector<std::size_t> uploaded_at;
  std::size_t visibility_capacity = 0;  // floats
  // Per model, uploaded once.
  GLuint rest = 0, bones = 0, weights = 0, coefficients = 0, feature_offsets = 0, feature_index = 0, indices = 0;
  std::uint32_t influences = 1;
  // CPU-side workspaces (no allocation per frame once warmed up).
  std::vector<float> mats_f, features_f, params_f, consts_f, readback;  // features_f: step-1 inputs u
  InputScratch inputs;
  std::unique_ptr<ShadeEngine> cpu_crowd;  // Synthesis::cpu with K > 1: its threaded mat-mat step 1

  GLuint* all_buffers[19] = {&positions, &normals, &tangents, &bitangents, &shades, &params, &features, &matrices,
                             &consts, &rest, &bones, &weights, &coefficients, &feature_offsets, &feature_index,
                             &indices, &lit_tables, &light_visibility, nullptr};

  void ensure_characters(std::size_t K_needed) {
    if (K_needed <= capacity_K) return;
    const std::size_t v4 = K_needed * n * 4 * sizeof(float);
    for (GLuint b : {positions, normals, tangents, bitangents, shades}) buffer_data(b, v4, nullptr, GL_DYNAMIC_COPY);
    if (options.synthesis == Synthesis::cpu)
      buffer_data(params, K_needed * n * std::size_t(d) * sizeof(float), nullptr, GL_STREAM_DRAW);
    buffer_data(features, K_needed * model->input_count() * sizeof(float), nullptr, GL_STREAM_DRAW);
    buffer_data(matrices, K_needed * character->bones.size() * 12 * sizeof(float), nullptr, GL_STREAM_DRAW);
    capacity_K = K_needed;
  }

  void bind_all() const {
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindPositions, positions);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindNormals, normals);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindTangents, tangents);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindBitangents, bitangents);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindShades, shades);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindConsts, consts);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindParams, params);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindCoefficients, coefficients);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindFeatureOffsets, feature_offsets);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindFeatureIndex, feature_index);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindFeatures, features);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindRest, rest);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindBones, bones);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindWeights, weights);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindMatrices, matrices);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindLitTables, lit_tables);
    glBindBufferBase(GL_SHADER_STORAGE_BUFFER, kBindLightVisibility, light_visibility);
  }

  // A lit frame's buffers: the prefiltered tables when their source changed (by storage: data
  // pointer and size), the levels' offsets into the constants, the caller's visibility.
  void upload_lit(int flags) {
    if ((flags & kFlagHybrid) != 0) {
      const auto same = [](std::span<const float> a, std::span<const float> b) {
        return a.data() == b.data() && a.size() == b.size();
      };
      if (!std::equal(lit.source.begin(), lit.source.end(), uploaded.begin(), uploaded.end(), same)) {
        std::size_t total = 0;
        uploaded_at.clear();
        for (std::span<const float> t : lit.source) uploaded_at.push_back(total), total += t.size();
        GLint64 limit = 0;
        glGetInteger64v(GL_MAX_SHADER_STORAGE_BLOCK_SIZE, &limit);
        if (double(total) * 4 > double(limit))
          fail("gpu shade: the prefiltered residual's tables (" + std::to_string(total * 4 >> 20) +
               " MiB) exceed this device's shader storage block size (" + std::to_string(limit >> 20) + " MiB)");
        buffer_data(lit_tables, total * sizeof(float), nullptr, GL_STATIC_DRAW);
        for (std::size_t i = 0; i < lit.source.size(); ++i)
          glNamedBufferSubData(lit_tables, GLintptr(uploaded_at[i] * 4), GLsizeiptr(lit.source[i].size() * 4),
                               lit.source[i].data());
        uploaded.assign(lit.source.begin(), lit.source.end());
      }
      for (int l = 0; l < lit.levels; ++l) {
        std::size_t i = 0;
        while (i < uploaded.size() && uploaded[i].data() != lit.level_rgb[l]) ++i;
        if (i == uploaded.size()) fail("gpu shade: a prefiltered level is not among the uploaded tables");
        set_level_offset(consts_f, l, uploaded_at[i]);
      }
    }
    if ((flags & kFlagGivenVisibility) != 0) {
      if (lit.visibility.size() > visibility_capacity) {
        buffer_data(light_visibility, lit.visibility.size() * sizeof(float), nullptr, GL_STREAM_DRAW);
        visibility_capacity = lit.visibility.size();
      }
      glNamedBufferSubData(light_visibility, 0, GLsizeiptr(lit.visibility.size() * 4), lit.visibility.data());
    }
  }

  // One invocation per (character, vertex); grids wider than 65535 groups wrap into y.
  void dispatch(std::size_t invocations) const {
    const std::size_t groups = (invocations + kLocalSize - 1) / kLocalSize;
    const std::size_t gx = std::min<std::size_t>(groups, 65535), gy = (groups + gx - 1) / gx;
    glDispatchCompute(GLuint(gx), GLuint(gy), 1);
  }
};

GpuShadeEngine::GpuShadeEngine(const PoseModel& model, GpuShadeOptions options)
    : GpuShadeEngine(model.character, model, options) {}

GpuShadeEngine::GpuShadeEngine(const Character& character, const PoseModel& model, GpuShadeOptions options)
    : s_(std::make_unique<State>()) {
  model.validate("model");
  if (&character != &model.character) {
    character.validate("character");
    check_model_matches(character, model);
  }
  if (model.params_per_vertex > kMaxParams - 2) fail("gpu shade: model has too many parameters per vertex");
  if (model.vertex_count() == 0) fail("gpu shade: model has no vertices");
  if (epoxy_gl_version() < 45)
    fail("gpu shade: no current OpenGL 4.5 context (create a zhskin::gl::HeadlessContext or a 4.5 window first)");
  State& s = *s_;
  s.model = &model;
  s.character = &character;
  s.options = options;
  s.n = model.vertex_count();
  s.d = model.params_per_vertex;
  s.n_padded = (s.n + kSynthesisBlock - 1) / kSynthesisBlock * kSynthesisBlock;
  s.skin_program = compile_program(skinning_shader_source(), "skinning");
  try {
    s.shade_program = compile_program(shading_shader_source(model), "shading");
  } catch (...) {
    glDeleteProgram(s.skin_program);
    throw;
  }
  for (GLuint** b = s.all_buffers; *b; ++b) glCreateBuffers(1, *b);

  // Rest frames (3 vec4 per vertex) and the padded fixed-k weights (bone 0 / weight 0 padding,
  // the CPU Skinner's accumulation order).
  const Character& c = character;
  std::vector<float> rest(s.n * 12, 0.0f);
  for (std::size_t v = 0; v < s.n; ++v) {
    for (int j = 0; j < 3; ++j) {
      rest[v * 12 + j] = c.rest_positions[v](j);
      rest[v * 12 + 4 + j] = c.rest_normals[v](j);
      rest[v * 12 + 8 + j] = c.rest_tangents[v](j);
    }
    rest[v * 12 + 3] = 1.0f;
  }
  buffer_data(s.rest, rest.size() * sizeof(float), rest.data(), GL_STATIC_DRAW);
  s.influences = std::uint32_t(std::max<std::size_t>(1, c.weights.max_influences()));
  std::vector<std::uint32_t> bones(s.n * s.influences, 0);
  std::vector<float> weights(s.n * s.influences, 0.0f);
  for (std::size_t v = 0; v < s.n; ++v)
    for (std::uint32_t q = c.weights.offsets[v]; q < c.weights.offsets[v + 1]; ++q) {
      bones[v * s.influences + (q - c.weights.offsets[v])] = c.weights.bones[q];
      weights[v * s.influences + (q - c.weights.offsets[v])] = c.weights.values[q];
    }
  buffer_data(s.bones, bones.size() * 4, bones.data(), GL_STATIC_DRAW);
  buffer_data(s.weights, weights.size() * 4, weights.data(), GL_STATIC_DRAW);
  buffer_data(s.indices, c.triangles.size() * 4, c.triangles.data(), GL_STATIC_DRAW);
  // Step 1 data (GPU synthesis only): the model's coefficients re-laid in lane-contiguous
  // blocks of kSynthesisBlock vertices (gpu_shade_detail.hpp).
  if (options.synthesis == Synthesis::gpu) {
    const std::size_t W = kSynthesisBlock, d = std::size_t(s.d), d4 = (d + 3) / 4 * 4;
    const BlockRowLayout layout = block_row_layout(model, W);
    const std::vector<std::uint32_t>& block_rows = layout.rows;
    const std::vector<std::uint32_t> block_features(layout.inputs.begin(), layout.inputs.end());
    std::vector<float> block_coeffs(block_features.size() * d4 * W, 0.0f);
    for (std::size_t p = 0; p < s.n; ++p)
      for (std::uint32_t r = model.feature_offsets[p]; r < model.feature_offsets[p + 1]; ++r)
        for (std::size_t q = 0; q < d; ++q)  // vec4 (row, q / 4, lane), component q % 4
          block_coeffs[((layout.row_of[r] * (d4 / 4) + q / 4) * W + p % W) * 4 + q % 4] =
              model.coefficients[std::size_t(r) * d + q];
    s.coefficient_bytes = block_coeffs.size() * 4 + block_rows.size() * 4 + block_features.size() * 4;
    buffer_data(s.coefficients, block_coeffs.size() * 4, block_coeffs.data(), GL_STATIC_DRAW);
    buffer_data(s.feature_offsets, block_rows.size() * 4, block_rows.data(), GL_STATIC_DRAW);
    buffer_data(s.feature_index, block_features.size() * 4, block_features.data(), GL_STATIC_DRAW);
  } else {
    for (GLuint b : {s.coefficients, s.feature_offsets, s.feature_index}) buffer_data(b, 16, nullptr, GL_STATIC_DRAW);
  }
  buffer_data(s.consts, kConstTotal * sizeof(float), nullptr, GL_STREAM_DRAW);
  buffer_data(s.lit_tables, 16, nullptr, GL_STATIC_DRAW);
  buffer_data(s.light_visibility, 16, nullptr, GL_STREAM_DRAW);
  s.ensure_characters(1);
  if (glGetError() != GL_NO_ERROR) fail("gpu shade: OpenGL error while allocating the buffers");
}

GpuShadeEngine::~GpuShadeEngine() {
  if (!s_) return;
  for (GLuint** b = s_->all_buffers; *b; ++b)
    if (**b) glDeleteBuffers(1, *b);
  if (s_->skin_program) glDeleteProgram(s_->skin_program);
  if (s_->shade_program) glDeleteProgram(s_->shade_program);
}

std::size_t GpuShadeEngine::vertex_count() const { return s_->n; }
std::size_t GpuShadeEngine::feature_count() const { return s_->model->feature_count(); }
std::size_t GpuShadeEngine::characters() const { return s_->K; }
const GpuShadeOptions& GpuShadeEngine::options() const { return s_->options; }
const PoseModel& GpuShadeEngine::model() const { return *s_->model; }
const Character& GpuShadeEngine::character() const { return *s_->character; }
unsigned GpuShadeEngine::positions_buffer() const { return s_->positions; }
unsigned GpuShadeEngine::normals_buffer() const { return s_->normals; }
unsigned GpuShadeEngine::tangents_buffer() const { return s_->tangents; }
unsigned GpuShadeEngine::shades_buffer() const { return s_->shades; }
unsigned GpuShadeEngine::index_buffer() const { return s_->indices; }

void GpuShadeEngine::shade(const Pose& pose, std::span<const double> features, const FastShadeFrame& frame) {
  const std::vector<double> f(features.begin(), features.end());
  shade_crowd(std::span<const Pose>(&pose, 1), std::span<const std::vector<double>>(&f, 1), frame);
}

void GpuShadeEngine::shade(const Pose& pose, std::span<const double> features, const FastShadeFrame& frame,
                           std::vector<Eigen::Vector3f>& rgb) {
  shade(pose, features, frame);
  read_shades(rgb, 0);
}

void GpuShadeEngine::shade_crowd(std::span<const Pose> poses, std::span<const std::vector<double>> features,
                                 const FastShadeFrame& frame) {
  State& s = *s_;
  const std::size_t K = poses.size();
  if (K == 0) fail("shade: empty crowd");
  if (!features.empty() && features.size() != K)
    fail("shade: crowd of " + std::to_string(K) + " poses with " + std::to_string(features.size()) +
                 " feature vectors");
  const int flags = frame_constants(*s.model, frame, K, s.consts_f, s.lit) |
                    (s.options.synthesis == Synthesis::gpu ? kFlagGpuSynthesis : 0);
  const Character& c = *s.character;
  const PoseModel& m = *s.model;
  const std::size_t F = m.input_count(), nb = c.bones.size(), d = std::size_t(s.d);
  s.features_f.resize(K * F);
  s.mats_f.resize(K * nb * 12);
  if (s.options.synthesis == Synthesis::cpu) s.params_f.resize(K * s.n * d);
  for (std::size_t k = 0; k < K; ++k) {
    const Pose pose = poses[k].empty() ? rest_pose(c) : poses[k];
    check_pose(c, pose, K == 1 ? "shade" : "shade: crowd pose " + std::to_string(k));
    const std::vector<float>& fk = (features.empty() || features[k].empty())
                                       ? checked_inputs(m, pose_features(c, m.feature_spec, pose), s.inputs)
                                       : checked_inputs(m, features[k], s.inputs);
    std::copy(fk.begin(), fk.end(), s.features_f.begin() + k * F);
    const std::vector<Mat4> S = pose_skinning_matrices(c, pose);
    for (std::size_t b = 0; b < nb; ++b)
      for (int r = 0; r < 3; ++r)
        for (int col = 0; col < 4; ++col) s.mats_f[(k * nb + b) * 12 + 4 * r + col] = float(S[b](r, col));
    if (s.options.synthesis == Synthesis::cpu && K == 1) m.synthesize_unchecked(fk.data(), s.params_f.data());
  }
  if (s.options.synthesis == Synthesis::cpu && K > 1) {
    // Step 1 for the crowd on the CPU as one matrix-matrix product (every coefficient row read once
    // for all K feature vectors, oneTBB threads): ShadeEngine::synthesize_crowd.
    if (!s.cpu_crowd) s.cpu_crowd = std::make_unique<ShadeEngine>(m);
    s.cpu_crowd->synthesize_crowd(s.features_f, K, s.params_f);
  }
  while (glGetError() != GL_NO_ERROR) {
  }  // an earlier caller's error is not this frame's
  s.ensure_characters(K);
  s.K = K;
  if ((flags & kFlagLit) != 0) s.upload_lit(flags);
  glNamedBufferSubData(s.consts, 0, ((flags & kFlagLit) != 0 ? kConstTotal : kConstCount) * sizeof(float),
                       s.consts_f.data());
  glNamedBufferSubData(s.matrices, 0, GLsizeiptr(s.mats_f.size() * 4), s.mats_f.data());
  if (s.options.synthesis == Synthesis::cpu)
    glNamedBufferSubData(s.params, 0, GLsizeiptr(s.params_f.size() * 4), s.params_f.data());
  else
    glNamedBufferSubData(s.features, 0, GLsizeiptr(s.features_f.size() * 4), s.features_f.data());
  s.bind_all();

  const GLuint n = GLuint(s.n), KK = GLuint(K);
  // Step 0: skinning.
  glUseProgram(s.skin_program);
  glProgramUniform1ui(s.skin_program, glGetUniformLocation(s.skin_program, "n_vertices"), n);
  glProgramUniform1ui(s.skin_program, glGetUniformLocation(s.skin_program, "n_characters"), KK);
  glProgramUniform1ui(s.skin_program, glGetUniformLocation(s.skin_program, "n_padded"), GLuint(s.n_padded));
  glProgramUniform1ui(s.skin_program, glGetUniformLocation(s.skin_program, "n_influences"), s.influences);
  glProgramUniform1ui(s.skin_program, glGetUniformLocation(s.skin_program, "n_bones"), GLuint(nb));
  s.dispatch(K * s.n_padded);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  // Steps 1-5.
  glUseProgram(s.shade_program);
  const GLuint p = s.shade_program;
  glProgramUniform1ui(p, glGetUniformLocation(p, "n_vertices"), n);
  glProgramUniform1ui(p, glGetUniformLocation(p, "n_characters"), KK);
  glProgramUniform1ui(p, glGetUniformLocation(p, "n_padded"), GLuint(s.n_padded));
  glProgramUniform1ui(p, glGetUniformLocation(p, "n_features"), GLuint(F));
  glProgramUniform1i(p, glGetUniformLocation(p, "flags"), flags);
  s.dispatch(K * s.n_padded);
  glUseProgram(0);
  glMemoryBarrier(GL_VERTEX_ATTRIB_ARRAY_BARRIER_BIT | GL_ELEMENT_ARRAY_BARRIER_BIT | GL_SHADER_STORAGE_BARRIER_BIT |
                  GL_BUFFER_UPDATE_BARRIER_BIT);
  if (const GLenum e = glGetError(); e != GL_NO_ERROR)
    fail("gpu shade: OpenGL error " + std::to_string(e) + " during the frame");
}

void GpuShadeEngine::read_shades(std::vector<Eigen::Vector3f>& rgb, std::size_t k) const {
  State& s = *s_;
  if (k >= s.K) fail("gpu shade: no shades for character " + std::to_string(k) + " (shade first)");
  s.readback.resize(s.n * 4);
  glGetNamedBufferSubData(s.shades, GLintptr(k * s.n * 16), GLsizeiptr(s.n * 16), s.readback.data());
  rgb.resize(s.n);
  for (std::size_t v = 0; v < s.n; ++v) rgb[v] = Eigen::Vector3f(s.readback[4 * v], s.readback[4 * v + 1], s.readback[4 * v + 2]);
}

void GpuShadeEngine::read_skinned(SkinnedMesh& mesh, std::size_t k) const {
  State& s = *s_;
  if (k >= s.K) fail("gpu shade: no skinned mesh for character " + std::to_string(k) + " (shade first)");
  mesh.resize(s.n);
  const GLuint attrs[4] = {s.positions, s.normals, s.tangents, s.bitangents};
  std::vector<float>* dst[4][3] = {{&mesh.px, &mesh.py, &mesh.pz},
                                   {&mesh.nx, &mesh.ny, &mesh.nz},
                                   {&mesh.tx, &mesh.ty, &mesh.tz},
                                   {&mesh.bx, &mesh.by, &mesh.bz}};
  s.readback.resize(s.n * 4);
  for (int a = 0; a < 4; ++a) {
    glGetNamedBufferSubData(attrs[a], GLintptr(k * s.n * 16), GLsizeiptr(s.n * 16), s.readback.data());
    for (std::size_t v = 0; v < s.n; ++v)
      for (int j = 0; j < 3; ++j) (*dst[a][j])[v] = s.readback[4 * v + j];
  }
}

void GpuShadeEngine::finish() const { glFinish(); }

void GpuShadeEngine::reload_lit_tables() {
  s_->uploaded.clear();
  s_->uploaded_at.clear();
}

double GpuShadeEngine::synthesis_flops() const { return zhskin::synthesis_flops(*s_->model); }

double GpuShadeEngine::shading_flops_per_vertex(const Brdf& brdf, bool shadows) const {
  return zhskin::shading_flops_per_vertex(*s_->model, brdf, shadows);  // the same passes as ShadeEngine's
}

}  // namespace zhskin::gl
