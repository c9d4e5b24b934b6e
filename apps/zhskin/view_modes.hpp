// The viewer's shading modes (docs/viewer.md, docs/lighting.md): sh, lights and hybrid, the
// K brightest lights of the current map turned with it (the map's yaw and pitch turn the lights
// the same way), each light's visibility from a shadow map per light on the window's OpenGL
// context (shadow_map.hpp). Hybrid's Phong prefilter chain of the residual is built once per
// map, lazily, on a worker thread at the first switch (tens of seconds on a small machine);
// the viewer shades in the lights mode until it is there, with a message.
#pragma once

#include <future>
#include <map>
#include <memory>
#include <optional>
#include <string>

#include "light_visibility.hpp"
#include "zhskin/runtime/lit_shading.hpp"
#include "zhskin/runtime/shade_fast.hpp"
#include "zhskin/runtime/animation.hpp"
#include "zhskin/runtime/skinning.hpp"

namespace zhskin::cli {

class ViewModes {
 public:
  // lights: K taken out of each map; wait: build hybrid's chain in the calling thread
  // (screenshots, so they do not depend on the machine's speed).
  ViewModes(int lights, bool wait) : lights_(lights), wait_(wait) {}
  ~ViewModes();  // waits for a chain still being built

  int mode = 0;                 // LightingMode: 0 sh, 1 lights, 2 hybrid
  std::string status;           // what the panel shows under the mode combo
  double visibility_ms = 0;     // the shadow maps' last frame (smoothed)

  // The lit frame for this pose (the character skinned on the CPU for the shadow maps; the
  // window's context current), or null in the sh mode or when the mode cannot shade this BRDF
  // (status says why). R turns the map; shadows off: no light visibility (V_j = [ω_j·n > 0]).
  const FastLitFrame* prepare(const std::string& map_path, const Mat3& R, const Brdf& brdf, const Character& c,
                              const Pose& pose, bool shadows);

 private:
  struct Map {
    LitEnvironment base;
    std::future<PhongPrefilterChain> building;
    std::optional<PhongPrefilterChain> chain;
    double chain_s = 0;
  };
  Map& map_for(const std::string& path);
  const PhongPrefilterChain* chain_for(Map& m);

  int lights_;
  bool wait_;
  std::map<std::string, std::unique_ptr<Map>> maps_;
  LitEnvironment rotated_;
  FastLitFrame lit_;
  std::unique_ptr<LightVisibility> visibility_;
  std::unique_ptr<Skinner> skinner_;
  const Character* skinned_for_ = nullptr;
  SkinnedMesh mesh_;
};

// The mode combo and the keys (1 sh, 2 lights, 3 hybrid, M the next), in the current ImGui
// window (the viewer's panel).
void mode_controls(ViewModes& modes);

}  // namespace zhskin::cli
