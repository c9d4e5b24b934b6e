// For CLI tests: a small procedural character (a bending tube of 8 x 6), its bake (8 frames x
// 64 rays, no synthetic poses) and its model (hold-out every:4), made once per test process
// with the zhskin executable itself.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "test_support.hpp"
#include "zhskin/runtime/character_file.hpp"
#include "zhskin/runtime/procedural.hpp"

namespace zhskin::test {

struct SmallPipeline {
  std::string character, bake, model;
};

inline const SmallPipeline& small_pipeline() {
  static const SmallPipeline g = [] {
    SmallPipeline r;
    TubeParams p;
    p.segments = 8;
    p.rings = 6;
    p.clip_keys = 4;
    r.character = temp_dir() + "/good.zhchar";
    save_character(r.character, make_bending_tube(p).character);
    r.bake = temp_dir() + "/good.zhbake";
    r.model = temp_dir() + "/good.zhmodel";
    const std::string cli = cli_path();
    auto b = run_command(cli + " bake " + r.character + " --frames 8 --rays 64 --augment none --threads 1 -o " + r.bake);
    EXPECT_EQ(b.status, 0) << b.output;
    auto f = run_command(cli + " fit " + r.bake + " --holdout every:4 --threads 1 -o " + r.model);
    EXPECT_EQ(f.status, 0) << f.output;
    return r;
  }();
  return g;
}

}  // namespace zhskin::test
