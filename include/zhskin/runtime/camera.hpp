// The camera of the pictures, the renderer and the viewer (runtime): a pinhole camera, framing a
// box, the default view of a character (its tallest axis up), and the automatic exposure the
// CLI and the viewer share.
#pragma once

#include <Eigen/Core>
#include <vector>

#include "zhskin/runtime/character.hpp"

namespace zhskin {

struct Camera {
  Eigen::Vector3d eye = {0, 0, 5};
  Eigen::Vector3d target = {0, 0, 0};
  Eigen::Vector3d up = {0, 1, 0};
  double fov_y_degrees = 40;  // vertical field of view
  double near_plane = 1e-3;   // distance in front of the eye
};

// A camera looking at the centre of `box` from direction `view_dir` (from the target
// toward the eye), just far enough (plus 5 %) that all eight box corners fit the
// vertical and horizontal field of view for the given aspect (width / height).
Camera camera_framing(const Box3& box, const Eigen::Vector3d& view_dir, const Eigen::Vector3d& up,
                      double fov_y_degrees = 35, double aspect = 1.0);

// A camera for a character: up = the bounding box's tallest axis (tallest_axis), looking along
// `front` (an axis index 0..2, sign included as ±1..±3; 0 picks the shorter horizontal axis).
Camera character_camera(const Box3& box, int front = 0, double aspect = 1.0);
int tallest_axis(const Box3& box);  // 0, 1 or 2: the box's longest extent

// The automatic exposure: the mean luminance (Rec. 709, negative shades as 0) of the given linear
// shades maps to 0.3, i.e. 0.3 / mean, or 1 when the mean is not positive.
float auto_exposure(const std::vector<Eigen::Vector3f>& shades);

}  // namespace zhskin
