// bake_up_to_date (zhskin/offline/bake_up_to_date.hpp): an existing bake file against the job it should hold.
#include <filesystem>

#include "bake_checkpoint.hpp"
#include "zhskin/offline/bake_up_to_date.hpp"
#include "zhskin/runtime/error.hpp"

namespace zhskin {

bool bake_up_to_date(const std::string& path, const Character& c, const BakeSettings& settings, std::string* why) {
  auto reason = [&](const std::string& r) {
    if (why) *why = r;
    return false;
  };
  // The job itself: bake_visibility's own frame list and features, baking no frame.
  BakeRun plan;
  plan.frame_filter = [](std::size_t) { return false; };
  const Bake job = bake_visibility(c, settings, plan).bake;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return reason("not baked yet");
  Bake existing;
  try {
    existing = load_bake(path);
  } catch (const Error& e) {
    return reason(std::string("unreadable (") + e.what() + ")");
  }
  if (bake_fingerprint(existing) != bake_fingerprint(job)) return reason("baked from other inputs or settings");
  if (why) why->clear();
  return true;
}

}  // namespace zhskin
