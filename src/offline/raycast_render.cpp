// Ray-cast pictures of per-vertex values (docs/img): one primary ray per pixel.
#include <tbb/parallel_for.h>

#include <cmath>

#include "zhskin/offline/raycast.hpp"

namespace zhskin {

ImageRGB8 raycast_image(const RayScene& scene, const std::vector<std::uint32_t>& tris,
                        const std::vector<Vec3f>& colours, const Camera& cam, int width, int height,
                        const Vec3f& background) {
  ImageRGB8 img(width, height);
  const Eigen::Vector3d f = (cam.target - cam.eye).normalized();
  const Eigen::Vector3d r = f.cross(cam.up).normalized();
  const Eigen::Vector3d u = r.cross(f);
  const double th = std::tan(cam.fov_y_degrees * 3.14159265358979323846 / 360.0);
  const double aspect = double(width) / height;
  tbb::parallel_for(0, height, [&](int y) {
    for (int x = 0; x < width; ++x) {
      const double sx = (2.0 * (x + 0.5) / width - 1.0) * th * aspect, sy = (1.0 - 2.0 * (y + 0.5) / height) * th;
      const Eigen::Vector3f d = (f + sx * r + sy * u).normalized().cast<float>();
      const RayHit hit = scene.intersect(cam.eye.cast<float>(), d, float(cam.near_plane));
      Vec3f c = background;
      if (hit.t >= 0) {
        const std::uint32_t* t = &tris[3 * std::size_t(hit.triangle)];
        c = (1 - hit.u - hit.v) * colours[t[0]] + hit.u * colours[t[1]] + hit.v * colours[t[2]];
      }
      img.set(x, y, linear_to_srgb8(c.x()), linear_to_srgb8(c.y()), linear_to_srgb8(c.z()));
    }
  });
  return img;
}

}  // namespace zhskin
