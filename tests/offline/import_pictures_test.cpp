// Pictures of the default character at three frames of `Epileptisch` (docs/img/pose_*.png,
// docs/characters.md), drawn with the software rasteriser and a headlight. Always
// rendered into the scratch directory and checked for plausible coverage; written into
// docs/img when ZHSKIN_UPDATE_DOC_IMAGES=1.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>

#include "test_support.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/character.hpp"
#include "zhskin/runtime/skinning.hpp"
#include "zhskin/offline/import.hpp"
#include "zhskin/runtime/software_render.hpp"

using namespace zhskin;

TEST(PosePictures, DefaultCharacterThreeFrames) {
  const Character c = import_character(test::assimp_model("X/BCN_Epileptic.X")).character;
  const Clip& clip = c.clip("Epileptisch");
  const Skinner sk(c);
  const double times[3] = {0.0, 0.45 * clip.duration, 0.8 * clip.duration};
  std::vector<std::vector<Vec3f>> pos(3), nrm(3);
  Box3 all;
  for (int f = 0; f < 3; ++f) {
    SkinnedMesh m;
    sk.skin_pose(sample_clip(c, clip, times[f]), m);
    pos[f] = m.positions();
    nrm[f] = m.normals();
    const Box3 b = bounding_box(pos[f]);
    all.min = f == 0 ? b.min : all.min.cwiseMin(b.min);
    all.max = f == 0 ? b.max : all.max.cwiseMax(b.max);
  }
  // The character's bind pose (t = 0) lies along +y (its longest rest extent, issue 24): in
  // `Epileptisch` it lies on the floor (z up) and convulses, so look from the side and
  // above. ZHSKIN_POSE_VIEW="x,y,z" tries another view direction.
  const Box3 rest = bounding_box(c.rest_positions);
  int up_axis = 0;
  (rest.max - rest.min).maxCoeff(&up_axis);
  EXPECT_EQ(up_axis, 1);
  const Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  Eigen::Vector3d view(1.0, -0.35, 0.75);
  if (const char* v = std::getenv("ZHSKIN_POSE_VIEW")) std::sscanf(v, "%lf,%lf,%lf", &view.x(), &view.y(), &view.z());
  const int w = 480, h = 360;
  const Camera cam = camera_framing(all, view, up, 30, double(w) / h);
  const bool update_docs = std::getenv("ZHSKIN_UPDATE_DOC_IMAGES") && std::string(std::getenv("ZHSKIN_UPDATE_DOC_IMAGES")) == "1";
  std::vector<std::vector<std::uint8_t>> images;
  for (int f = 0; f < 3; ++f) {
    const auto colours = headlight_colours(pos[f], nrm[f], cam.eye);
    const ImageRGB8 img = render_mesh(pos[f], colours, c.triangles, cam, w, h, Vec3f(1, 1, 1));
    std::size_t covered = 0;
    for (std::size_t i = 0; i < img.rgb.size(); i += 3)
      if (img.rgb[i] != 255 || img.rgb[i + 1] != 255 || img.rgb[i + 2] != 255) ++covered;
    const double share = double(covered) / (w * h);
    std::printf("frame %d (t = %.3f s): %.1f%% of the pixels covered\n", f, times[f], 100 * share);
    EXPECT_GT(share, 0.04);
    EXPECT_LT(share, 0.7);
    const std::string name = "pose_" + std::to_string(f) + ".png";
    write_png(test::temp_dir() + "/" + name, w, h, img.rgb);
    if (update_docs) {
      std::filesystem::create_directories(test::source_dir() + "/docs/img");
      write_png(test::source_dir() + "/docs/img/" + name, w, h, img.rgb);
    }
    images.push_back(img.rgb);
  }
  // The poses differ visibly.
  for (int f = 1; f < 3; ++f) {
    std::size_t diff = 0;
    for (std::size_t i = 0; i < images[0].size(); ++i) diff += images[0][i] != images[f][i];
    EXPECT_GT(diff, images[0].size() / 100) << "frame " << f;
  }
}
