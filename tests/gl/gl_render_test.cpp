// The OpenGL renderer (zhskin/gl/gl_render.hpp) on the headless context (llvmpipe here):
// skinning in the vertex shader against the CPU skinner drawn by the software rasteriser,
// the tone map against image.hpp's tonemap_rgb, and a procedural character under a
// directional light whose per-vertex shades come from brute-force ray casting in this test
// (an independent source): lit on the lit side, dark on the other, darker in the crook of
// the bent joint with shadows on than off.
#include <epoxy/gl.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "gl_fixtures.hpp"
#include "test_support.hpp"
#include "zhskin/runtime/error.hpp"
#include "zhskin/gl/gl_context.hpp"
#include "zhskin/gl/gl_render.hpp"
#include "zhskin/runtime/image.hpp"
#include "zhskin/runtime/software_render.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::gl {
namespace {

class GlRender : public test::PerTestGlContext {};

struct Posed {
  Tube tube;
  std::vector<Mat4> skinning;
  SkinnedMesh mesh;
};

// The tube (no ground plane: the tube fills the frame) at clip time t (1: bent 90°),
// skinned on the CPU.
Posed bent_tube(double t = 1.0) {
  TubeParams params;
  params.with_plane = false;
  Posed p{make_bending_tube(params), {}, {}};
  const Character& c = p.tube.character;
  const Pose pose = sample_clip(c, c.clips.front(), t);
  p.skinning = pose_skinning_matrices(c, pose);
  Skinner(c).skin(p.skinning, p.mesh, Threading::serial);
  return p;
}

// Möller-Trumbore: does the ray o + t d (t > eps) hit any triangle?
bool occluded(const std::vector<Vec3f>& P, const std::vector<std::uint32_t>& tri, const Eigen::Vector3d& o,
              const Eigen::Vector3d& d) {
  for (std::size_t k = 0; k + 2 < tri.size(); k += 3) {
    const Eigen::Vector3d a = P[tri[k]].cast<double>(), b = P[tri[k + 1]].cast<double>(),
                          c = P[tri[k + 2]].cast<double>();
    const Eigen::Vector3d e1 = b - a, e2 = c - a, h = d.cross(e2);
    const double det = e1.dot(h);
    if (std::abs(det) < 1e-14) continue;
    const Eigen::Vector3d s = o - a;
    const double u = s.dot(h) / det;
    if (u < 0 || u > 1) continue;
    const Eigen::Vector3d q = s.cross(e1);
    const double v = d.dot(q) / det;
    if (v < 0 || u + v > 1) continue;
    if (e2.dot(q) / det > 1e-5) return true;
  }
  return false;
}

// Diffuse shade of a directional light, brute-force shadow rays: ambient + max(0, n·l) V(l).
std::vector<Eigen::Vector3f> directional_shades(const SkinnedMesh& m, const std::vector<std::uint32_t>& tri,
                                                const Eigen::Vector3d& l, bool shadows) {
  const std::vector<Vec3f> P = m.positions();
  std::vector<Eigen::Vector3f> out(m.count);
  for (std::size_t i = 0; i < m.count; ++i) {
    const Eigen::Vector3d n = m.normal(i).cast<double>(), p = P[i].cast<double>();
    double s = std::max(0.0, n.dot(l));
    if (shadows && s > 0 && occluded(P, tri, p + 1e-4 * n, l)) s = 0;
    out[i] = Eigen::Vector3f::Constant(float(0.03 + 0.9 * s));
  }
  return out;
}

// Mean luminance of `img` over the pixels where `mask` is bright (a mask image: white on black).
double masked_mean(const ImageRGB8& img, const ImageRGB8& mask, int* count = nullptr) {
  double sum = 0;
  int n = 0;
  for (std::size_t i = 0; i < img.rgb.size(); i += 3)
    if (mask.rgb[i] > 200) {
      sum += (img.rgb[i] + img.rgb[i + 1] + img.rgb[i + 2]) / 3.0;
      ++n;
    }
  if (count) *count = n;
  return n ? sum / n : 0;
}

ImageRGB8 gl_image(const Posed& p, const std::vector<Eigen::Vector3f>& colours, const Camera& cam, int w, int h,
                   int samples, float exposure = 0, Eigen::Vector3f background = Eigen::Vector3f::Zero()) {
  CharacterDraw draw(p.tube.character);
  draw.set_skinning(p.skinning);
  draw.set_colours(colours);
  OffscreenTarget target(w, h, samples);
  return render_image(draw, target, cam, {.exposure = exposure}, background);
}

Camera crook_camera(const SkinnedMesh& m, double aspect) {
  // From the -y side, a little from +x and below the joint: the crook and the lower -y side show.
  return camera_framing(bounding_box(m.positions()), Eigen::Vector3d(0.8, -1.0, 0.15), Eigen::Vector3d::UnitZ(), 35,
                        aspect);
}

TEST_F(GlRender, SkinnedImageAgreesWithTheSoftwareRasteriser) {
  const Posed p = bent_tube(0.7);
  const int w = 160, h = 120;
  const Camera cam = crook_camera(p.mesh, double(w) / h);
  std::vector<Eigen::Vector3f> colours(p.mesh.count);
  for (std::size_t i = 0; i < colours.size(); ++i)  // a smooth colour field over the mesh
    colours[i] = (0.5f * (p.mesh.normal(i) + Vec3f::Ones())).cwiseMax(0.05f);
  const ImageRGB8 gl = gl_image(p, colours, cam, w, h, 1);
  const std::vector<Vec3f> cpu_colours(colours.begin(), colours.end());
  const ImageRGB8 sw = render_mesh(p.mesh.positions(), cpu_colours, p.tube.character.triangles, cam, w, h,
                                   Vec3f::Zero());
  int covered_gl = 0, covered_sw = 0, both = 0, far_off = 0;
  double diff = 0;
  for (std::size_t i = 0; i < gl.rgb.size(); i += 3) {
    const bool a = gl.rgb[i] + gl.rgb[i + 1] + gl.rgb[i + 2] > 0, b = sw.rgb[i] + sw.rgb[i + 1] + sw.rgb[i + 2] > 0;
    covered_gl += a, covered_sw += b;
    if (a && b) {
      ++both;
      int d = 0;
      for (int k = 0; k < 3; ++k) d = std::max(d, std::abs(int(gl.rgb[i + k]) - int(sw.rgb[i + k])));
      diff += d;
      far_off += d > 24;
    }
  }
  std::printf("coverage GL %d, software %d, both %d; mean max-channel difference %.2f, %d pixels > 24\n", covered_gl,
              covered_sw, both, diff / std::max(1, both), far_off);
  ASSERT_GT(covered_sw, w * h / 20) << "the tube should fill a good part of the frame";
  // Coverage: the same silhouette up to edge pixels.
  EXPECT_GT(double(both) / std::max(covered_gl, covered_sw), 0.97) << covered_gl << " vs " << covered_sw;
  // Colours: the same interpolated colours up to rounding, except a few pixels where the
  // nearest surface differs at depth discontinuities.
  EXPECT_LT(diff / both, 2.0);
  EXPECT_LT(double(far_off) / both, 0.02);
}

TEST_F(GlRender, ToneMapsAsImageHpp) {
  const Posed p = bent_tube(0.0);
  const Camera cam = crook_camera(p.mesh, 1.0);
  for (float value : {0.02f, 0.3f, 1.7f, 9.0f}) {
    const Eigen::Vector3f c(value, 0.5f * value, 2.0f * value);
    const ImageRGB8 img = gl_image(p, std::vector<Eigen::Vector3f>(p.mesh.count, c), cam, 64, 64, 1, 1.3f);
    const auto want = tonemap_rgb(c, 1.3f);
    const std::uint8_t* centre = &img.rgb[(32 * 64 + 32) * 3];
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(int(centre[k]), int(want[k]), 1) << "value " << value << " channel " << k;
  }
}

TEST_F(GlRender, DirectionalLightLitSideDarkSideAndCrookShadow) {
  const Posed p = bent_tube(1.0);  // bent 90°: the upper half over the crook
  const std::vector<std::uint32_t>& tri = p.tube.character.triangles;
  const Eigen::Vector3d l = Eigen::Vector3d(0, -1, 0.25).normalized();  // from the -y side, a little above
  const int w = 200, h = 160;
  const std::vector<Eigen::Vector3f> shades_on = directional_shades(p.mesh, tri, l, true),
                                     shades_off = directional_shades(p.mesh, tri, l, false);
  // Two views: from +x (both the -y side facing the light and the +y side facing away show
  // at an angle) and into the crook.
  const Camera side_cam = camera_framing(bounding_box(p.mesh.positions()), Eigen::Vector3d(1, 0, 0.1),
                                         Eigen::Vector3d::UnitZ(), 35, double(w) / h);
  const Camera cam = crook_camera(p.mesh, double(w) / h);
  const ImageRGB8 side = gl_image(p, shades_on, side_cam, w, h, 4);
  const ImageRGB8 on = gl_image(p, shades_on, cam, w, h, 4);
  const ImageRGB8 off = gl_image(p, shades_off, cam, w, h, 4);
  if (const char* dir = std::getenv("ZHSKIN_TEST_PICTURES")) {
    write_png(std::string(dir) + "/gl_tube_side.png", side);
    write_png(std::string(dir) + "/gl_tube_shadows_on.png", on);
    write_png(std::string(dir) + "/gl_tube_shadows_off.png", off);
  }

  // Masks (white where a vertex class is drawn): lower side vertices facing the light and
  // facing away, and the crook (the -y side within 1.5 radii of the joint ring).
  const TubeParams& tp = p.tube.params;
  const double z_joint = tp.gap + tp.length / 2;
  const std::vector<Vec3f> rest = p.tube.character.rest_positions;
  const std::size_t side_vertices = std::size_t(tp.rings * tp.segments);
  auto mask = [&](const Camera& view, auto pick) {
    std::vector<Eigen::Vector3f> m(p.mesh.count, Eigen::Vector3f::Zero());
    for (std::size_t i = 0; i < side_vertices; ++i)
      if (pick(i)) m[i] = Eigen::Vector3f::Ones();
    return gl_image(p, m, view, w, h, 1);
  };
  auto facing = [&](std::size_t i) { return p.mesh.normal(i).cast<double>().dot(l); };
  const ImageRGB8 lit_mask = mask(side_cam, [&](std::size_t i) { return rest[i].z() < z_joint - 0.2 && facing(i) > 0.6; });
  const ImageRGB8 dark_mask = mask(side_cam, [&](std::size_t i) { return rest[i].z() < z_joint - 0.2 && facing(i) < -0.6; });
  const ImageRGB8 crook_mask = mask(cam, [&](std::size_t i) {
    return std::abs(rest[i].z() - z_joint) < 1.5 * tp.radius && rest[i].y() < -0.7 * tp.radius;
  });
  int n_lit = 0, n_dark = 0, n_crook = 0;
  const double lit = masked_mean(side, lit_mask, &n_lit), dark = masked_mean(side, dark_mask, &n_dark);
  const double crook_on = masked_mean(on, crook_mask, &n_crook), crook_off = masked_mean(off, crook_mask);
  std::printf("lit %.1f (%d px), dark %.1f (%d px), crook %.1f with shadows vs %.1f without (%d px)\n", lit, n_lit,
              dark, n_dark, crook_on, crook_off, n_crook);
  ASSERT_GT(n_lit, 50);
  ASSERT_GT(n_dark, 50);
  ASSERT_GT(n_crook, 20);
  EXPECT_GT(lit, 150) << "the lit side is bright";
  EXPECT_LT(dark, 40) << "the side facing away is dark";
  EXPECT_LT(crook_on, 0.6 * crook_off) << "the crook is darker with shadows on (" << crook_on << " vs " << crook_off
                                       << ")";
}

TEST_F(GlRender, ExternalColourBufferDrawsTheSameAsUploadedColours) {
  const Posed p = bent_tube(0.5);
  const Camera cam = crook_camera(p.mesh, 1.0);
  std::vector<Eigen::Vector3f> colours(p.mesh.count);
  std::vector<float> rgba(p.mesh.count * 4, 7.0f);
  for (std::size_t i = 0; i < colours.size(); ++i) {
    colours[i] = Eigen::Vector3f(float(i % 7) / 7, float(i % 5) / 5, float(i % 3) / 3);
    for (int k = 0; k < 3; ++k) rgba[4 * i + k] = colours[i][k];
  }
  CharacterDraw draw(p.tube.character);
  draw.set_skinning(p.skinning);
  draw.set_colours(colours);
  OffscreenTarget target(64, 64, 1);
  const ImageRGB8 a = render_image(draw, target, cam, {});
  unsigned buffer = 0;
  glCreateBuffers(1, &buffer);
  glNamedBufferData(buffer, GLsizeiptr(rgba.size() * sizeof(float)), rgba.data(), GL_STATIC_DRAW);
  draw.use_colour_buffer(buffer, 4);
  const ImageRGB8 b = render_image(draw, target, cam, {});
  glDeleteBuffers(1, &buffer);
  EXPECT_EQ(a.rgb, b.rgb);
}

TEST_F(GlRender, BadInputIsAClearError) {
  const Posed p = bent_tube(0.5);
  CharacterDraw draw(p.tube.character);
  EXPECT_NE(test::expect_error([&] { draw.set_colours(std::vector<Eigen::Vector3f>(3)); }).find("3 colours"),
            std::string::npos);
  EXPECT_NE(test::expect_error([&] { draw.set_skinning({}); }).find("skinning matrices"), std::string::npos);
  OffscreenTarget target(8, 8, 1);
  EXPECT_NE(test::expect_error([&] { render_image(draw, target, Camera{}, {}); }).find("no colours"),
            std::string::npos);
  EXPECT_NE(test::expect_error([] { OffscreenTarget(0, 8); }).find("image size"), std::string::npos);
}

}  // namespace
}  // namespace zhskin::gl
