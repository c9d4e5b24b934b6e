// The camera (camera.hpp): framing a box, a character's default view, the automatic exposure.
#include "zhskin/runtime/camera.hpp"

#include <algorithm>
#include <cmath>

namespace zhskin {
namespace {
constexpr double kPi = 3.14159265358979323846;
}  // namespace

Camera camera_framing(const Box3& box, const Eigen::Vector3d& view_dir, const Eigen::Vector3d& up, double fov_y_degrees,
                      double aspect) {
  Camera cam;
  cam.target = 0.5 * (box.min + box.max);
  cam.up = up;
  cam.fov_y_degrees = fov_y_degrees;
  const Eigen::Vector3d v = view_dir.normalized();  // target -> eye
  const Eigen::Vector3d r = (-v).cross(up).normalized(), u = r.cross(-v);
  const double tan_y = std::tan(0.5 * fov_y_degrees * kPi / 180), tan_x = tan_y * aspect;
  // Smallest eye distance with every box corner inside the frustum: a corner at offset c
  // from the target is at depth dist - c·v and needs |c·r| <= tan_x·depth, |c·u| <= tan_y·depth.
  double dist = 1e-9;
  for (int k = 0; k < 8; ++k) {
    const Eigen::Vector3d corner((k & 1) ? box.max.x() : box.min.x(), (k & 2) ? box.max.y() : box.min.y(),
                                 (k & 4) ? box.max.z() : box.min.z());
    const Eigen::Vector3d c = corner - cam.target;
    dist = std::max(dist, std::max(std::abs(c.dot(r)) / tan_x, std::abs(c.dot(u)) / tan_y) + c.dot(v));
  }
  dist *= 1.05;  // a small margin
  cam.eye = cam.target + dist * v;
  cam.near_plane = std::max(1e-6, 1e-4 * dist);
  return cam;
}

int tallest_axis(const Box3& box) {
  const Eigen::Vector3d ext = box.max - box.min;
  int up = 0;
  for (int i = 1; i < 3; ++i)
    if (ext[i] > ext[up]) up = i;
  return up;
}

Camera character_camera(const Box3& box, int front, double aspect) {
  const Eigen::Vector3d ext = box.max - box.min;
  const int up = tallest_axis(box);
  const int h1 = (up + 1) % 3, h2 = (up + 2) % 3;
  Eigen::Vector3d view = Eigen::Vector3d::Zero();
  if (front == 0) {
    view[ext[h1] < ext[h2] ? h1 : h2] = 1;
  } else {
    view[std::abs(front) - 1] = front > 0 ? 1 : -1;
  }
  Eigen::Vector3d upv = Eigen::Vector3d::Zero();
  upv[up] = 1;
  return camera_framing(box, view, upv, 30, aspect);
}

float auto_exposure(const std::vector<Eigen::Vector3f>& shades) {
  double sum = 0;
  for (const Eigen::Vector3f& c : shades) sum += std::max(0.0f, 0.2126f * c.x() + 0.7152f * c.y() + 0.0722f * c.z());
  const double mean = shades.empty() ? 0.0 : sum / double(shades.size());
  return mean > 0 ? float(0.3 / mean) : 1.0f;
}

}  // namespace zhskin
