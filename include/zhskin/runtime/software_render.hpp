// A tiny software rasteriser for pictures (docs/img): triangle meshes with per-vertex
// colours, a look-at perspective camera, a z-buffer and Gouraud (perspective-correct)
// colour interpolation into an 8-bit RGB image (zhskin/runtime/image.hpp). Both faces of a
// triangle are drawn; triangles with a vertex behind the near plane are skipped.
#pragma once

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "zhskin/runtime/camera.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/image.hpp"

namespace zhskin {

// Draws the mesh into `image` (already sized; not cleared). colours: linear RGB in
// [0, 1] per vertex, written as 8-bit values (clamped, no sRGB curve). `depth` is the
// z-buffer (view distance per pixel); pass an empty vector to have it created at +inf.
void draw_mesh(const std::vector<Vec3f>& positions, const std::vector<Vec3f>& colours,
               const std::vector<std::uint32_t>& triangles, const Camera& camera, ImageRGB8& image,
               std::vector<float>& depth);

// Convenience: a fresh image filled with `background`, the mesh drawn into it.
ImageRGB8 render_mesh(const std::vector<Vec3f>& positions, const std::vector<Vec3f>& colours,
                      const std::vector<std::uint32_t>& triangles, const Camera& camera, int width, int height,
                      const Vec3f& background = Vec3f(1, 1, 1));

// Simple headlight shading: colour = base · (ambient + (1 - ambient) |n · l|), l the
// unit direction from the vertex to the eye (two-sided).
std::vector<Vec3f> headlight_colours(const std::vector<Vec3f>& positions, const std::vector<Vec3f>& normals,
                                     const Eigen::Vector3d& eye, const Vec3f& base = Vec3f(0.85f, 0.75f, 0.65f),
                                     float ambient = 0.15f);

// PNG from raw rows (top row first, 3 bytes a pixel), atomic write (stb_image_write to
// memory, then write_file_atomic). Throws Error naming path.
void write_png(const std::string& path, int width, int height, const std::vector<std::uint8_t>& rgb);

}  // namespace zhskin
