// Batch bakes (`zhskin bake --batch FILE`, docs/formats.md "Batch job file"): what lets a
// batch skip a job that is already baked.
#pragma once

#include <string>

#include "zhskin/offline/bake.hpp"

namespace zhskin {

// True when `path` holds a valid bake file of exactly the job bake_visibility(c, settings)
// would bake: the same bake fingerprint (settings, character, frame list, feature joints;
// the one the checkpoint uses). False, with the reason in *why, when the file is missing,
// unreadable or made from other inputs. Throws Error on bad settings.
bool bake_up_to_date(const std::string& path, const Character& c, const BakeSettings& settings,
                     std::string* why = nullptr);

}  // namespace zhskin
