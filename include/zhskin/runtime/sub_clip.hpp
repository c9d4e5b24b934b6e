// Named sub-clips (issue 20): game exports often put every motion in one timeline (stand
// 0-79, walk 168-187, ...). A sub-clip is a named range of a clip that becomes a clip of its
// own, appended to the character: its tracks are the source's cut to [start, end] (the keys
// inside, plus the sampled values at both ends) and shifted to start at 0. So it behaves as
// a clip everywhere (bake --animation, fit --holdout animation:NAME, eval, shade, render, the
// viewer) and is stored in every bake and model, which embed the character.
//
// The CLI's `--clip NAME=CLIP:START-END` (bake, demo, info): START and END in seconds, or in
// the clip's ticks with a `t` suffix (`walk=Take 001:168-187t`; a suffix on one bound applies
// to a bare other; `s` says seconds). CLIP may itself contain ':' (the range follows the
// last one). docs/characters.md, "Several motions in one clip".
#pragma once

#include <string>
#include <utility>
#include <vector>

#include "zhskin/runtime/character.hpp"

namespace zhskin {

struct SubClipSpec {
  std::string name;    // the new clip's name
  std::string source;  // the clip it is cut from
  double start = 0, end = 0;
  bool start_in_ticks = false, end_in_ticks = false;  // else seconds
  std::string text;    // the spec as given (for messages and cache keys)
};

// Parses NAME=CLIP:START-END[t]; throws a one-line Error naming the spec.
SubClipSpec parse_sub_clip(const std::string& spec);

// Appends the sub-clip to c (its source must exist, its name must not; START < END, both
// within the source clip's [0, duration]); returns it. Throws a one-line Error.
const Clip& add_sub_clip(Character& c, const SubClipSpec& spec);

// Parses and appends every spec in order (a later spec may cut an earlier sub-clip).
void add_sub_clips(Character& c, const std::vector<std::string>& specs);

// The names the specs define, in order (what a bake of the sub-clips alone asks for).
std::vector<std::string> sub_clip_names(const std::vector<std::string>& specs);

// Where a clip has keys, to find its motions: the span from its first key to its last
// (over every track and component) and the keyed ranges, the maximal runs of key times
// without a gap longer than kKeyGapFactor times the median spacing of the distinct key
// times (one range when the clip is keyed throughout). Seconds. A clip without keys has
// an empty span (first > last) and no ranges.
inline constexpr double kKeyGapFactor = 4.0;
struct ClipKeys {
  double first = 0, last = -1;
  std::vector<std::pair<double, double>> ranges;
  std::size_t distinct_times = 0;
};
ClipKeys clip_keys(const Clip& clip);

}  // namespace zhskin
