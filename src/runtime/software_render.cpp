// Tiny software rasteriser (zhskin/runtime/software_render.hpp): edge functions at pixel centres, a
// z-buffer of view distances, perspective-correct Gouraud colours.
#include <algorithm>
#include <cmath>
#include <limits>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/software_render.hpp"

namespace zhskin {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

void draw_mesh(const std::vector<Vec3f>& positions, const std::vector<Vec3f>& colours,
               const std::vector<std::uint32_t>& triangles, const Camera& camera, ImageRGB8& image,
               std::vector<float>& depth) {
  const int w = image.width, h = image.height;
  if (w <= 0 || h <= 0 || image.rgb.size() != std::size_t(w) * h * 3) fail("draw_mesh: bad image size");
  if (colours.size() != positions.size()) fail("draw_mesh: one colour per vertex needed");
  if (depth.size() != std::size_t(w) * h) depth.assign(std::size_t(w) * h, std::numeric_limits<float>::infinity());
  const Eigen::Vector3d f = (camera.target - camera.eye).normalized();
  const Eigen::Vector3d r = f.cross(camera.up).normalized();
  const Eigen::Vector3d u = r.cross(f);
  const double focal = 1.0 / std::tan(0.5 * camera.fov_y_degrees * kPi / 180);
  const double aspect = double(w) / h;
  struct Projected {
    double sx, sy, z;  // pixel coordinates, view depth
  };
  std::vector<Projected> pr(positions.size());
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const Eigen::Vector3d d = positions[i].cast<double>() - camera.eye;
    const double z = d.dot(f);
    const double nx = focal * d.dot(r) / (z * aspect), ny = focal * d.dot(u) / z;
    pr[i] = {(nx + 1) * 0.5 * w, (1 - ny) * 0.5 * h, z};
  }
  for (std::size_t t = 0; t + 2 < triangles.size(); t += 3) {
    const std::uint32_t ia = triangles[t], ib = triangles[t + 1], ic = triangles[t + 2];
    if (ia >= pr.size() || ib >= pr.size() || ic >= pr.size()) fail("draw_mesh: triangle index out of range");
    const Projected &a = pr[ia], &b = pr[ib], &c = pr[ic];
    if (a.z < camera.near_plane || b.z < camera.near_plane || c.z < camera.near_plane) continue;
    const double area = (b.sx - a.sx) * (c.sy - a.sy) - (b.sy - a.sy) * (c.sx - a.sx);
    if (!(std::abs(area) > 1e-12)) continue;
    const int x0 = std::max(0, int(std::floor(std::min({a.sx, b.sx, c.sx}))));
    const int x1 = std::min(w - 1, int(std::ceil(std::max({a.sx, b.sx, c.sx}))));
    const int y0 = std::max(0, int(std::floor(std::min({a.sy, b.sy, c.sy}))));
    const int y1 = std::min(h - 1, int(std::ceil(std::max({a.sy, b.sy, c.sy}))));
    const Vec3f ca = colours[ia] / float(a.z), cb = colours[ib] / float(b.z), cc = colours[ic] / float(c.z);
    for (int y = y0; y <= y1; ++y)
      for (int x = x0; x <= x1; ++x) {
        const double px = x + 0.5, py = y + 0.5;
        // Barycentrics from edge functions (either winding).
        const double wa = ((b.sx - px) * (c.sy - py) - (b.sy - py) * (c.sx - px)) / area;
        const double wb = ((c.sx - px) * (a.sy - py) - (c.sy - py) * (a.sx - px)) / area;
        const double wc = 1 - wa - wb;
        if (wa < 0 || wb < 0 || wc < 0) continue;
        const double inv_z = wa / a.z + wb / b.z + wc / c.z;
        const float z = float(1 / inv_z);
        float& zb = depth[std::size_t(y) * w + x];
        if (!(z < zb)) continue;
        zb = z;
        const Vec3f col = (float(wa) * ca + float(wb) * cb + float(wc) * cc) * z;
        std::uint8_t* p = &image.rgb[(std::size_t(y) * w + x) * 3];
        for (int k = 0; k < 3; ++k) p[k] = std::uint8_t(std::lround(std::clamp(col[k], 0.0f, 1.0f) * 255.0f));
      }
  }
}

ImageRGB8 render_mesh(const std::vector<Vec3f>& positions, const std::vector<Vec3f>& colours,
                      const std::vector<std::uint32_t>& triangles, const Camera& camera, int width, int height,
                      const Vec3f& background) {
  if (width <= 0 || height <= 0 || width > 16384 || height > 16384) fail("render_mesh: bad image size");
  ImageRGB8 img(width, height);
  for (std::size_t i = 0; i < img.rgb.size(); i += 3)
    for (int k = 0; k < 3; ++k) img.rgb[i + k] = std::uint8_t(std::lround(std::clamp(background[k], 0.0f, 1.0f) * 255.0f));
  std::vector<float> depth;
  draw_mesh(positions, colours, triangles, camera, img, depth);
  return img;
}

std::vector<Vec3f> headlight_colours(const std::vector<Vec3f>& positions, const std::vector<Vec3f>& normals,
                                     const Eigen::Vector3d& eye, const Vec3f& base, float ambient) {
  std::vector<Vec3f> c(positions.size());
  for (std::size_t i = 0; i < positions.size(); ++i) {
    const Eigen::Vector3d l = (eye - positions[i].cast<double>()).normalized();
    const float ndl = float(std::abs(l.dot(normals[i].cast<double>())));
    c[i] = base * (ambient + (1 - ambient) * ndl);
  }
  return c;
}

void write_png(const std::string& path, int width, int height, const std::vector<std::uint8_t>& rgb) {
  if (width <= 0 || height <= 0 || rgb.size() != std::size_t(width) * height * 3)
    fail(path, "write_png: " + std::to_string(rgb.size()) + " bytes for a " + std::to_string(width) + "x" +
                   std::to_string(height) + " RGB image");
  ImageRGB8 img(width, height);
  img.rgb = rgb;
  write_png(path, img);  // zhskin/runtime/image.hpp: stbi_write_png_to_func + write_file_atomic
}

}  // namespace zhskin
