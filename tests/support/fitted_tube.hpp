// For CLI tests that link the offline library: the procedural tube with its ground plane,
// baked over its bend clip (30 frames x 512 rays) and fitted with the default settings,
// written once per test process. Header-only so runtime-only tests do not link offline code.
#pragma once

#include <string>

#include "test_support.hpp"
#include "zhskin/offline/bake.hpp"
#include "zhskin/offline/fit.hpp"
#include "zhskin/offline/fit_settings.hpp"
#include "zhskin/runtime/model.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::test {

inline const std::string& fitted_tube_model_path() {
  static const std::string path = [] {
    const Tube tube = make_bending_tube({.segments = 16, .rings = 13});
    BakeSettings bs;
    bs.frames = 30;
    bs.rays = 512;
    const std::string p = temp_dir() + "/tube.zhmodel";
    save_model(p, fit_model(bake_visibility(tube.character, bs).bake, FitSettings{}));
    return p;
  }();
  return path;
}

}  // namespace zhskin::test
