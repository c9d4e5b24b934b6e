// Named sub-clips and the key ranges of a clip (zhskin/runtime/sub_clip.hpp, docs/characters.md).
#include "zhskin/runtime/sub_clip.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <cstdio>

#include "zhskin/runtime/error.hpp"
#include "zhskin/runtime/animation.hpp"

namespace zhskin {

namespace {

constexpr const char* kSyntax = "expected NAME=CLIP:START-END, in seconds or in ticks with a t suffix (walk=Take 001:168-187t)";

[[noreturn]] void bad_spec(const std::string& spec, const std::string& why) { fail("--clip '" + spec + "': " + why); }

std::string num(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%.6g", x);
  return b;
}

// A non-negative number then an optional unit suffix (s or t); advances at. Returns false
// when there is no number there.
bool parse_bound(const std::string& s, std::size_t& at, double& value, char& unit) {
  while (at < s.size() && s[at] == ' ') ++at;
  if (at >= s.size() || !(std::isdigit(static_cast<unsigned char>(s[at])) || s[at] == '.')) return false;
  const char* begin = s.c_str() + at;
  char* end = nullptr;
  value = std::strtod(begin, &end);
  if (end == begin || !std::isfinite(value)) return false;
  at += static_cast<std::size_t>(end - begin);
  unit = 0;
  if (at < s.size() && (s[at] == 's' || s[at] == 't')) unit = s[at++];
  while (at < s.size() && s[at] == ' ') ++at;
  return true;
}

// The keys of one component cut to [s, e] and shifted to 0: the sampled value at s, the
// keys strictly inside, the sampled value at e.
template <class V>
void cut_keys(const std::vector<double>& times, const std::vector<V>& values, double s, double e, const V& at_start,
              const V& at_end, std::vector<double>& out_times, std::vector<V>& out_values) {
  if (times.empty()) return;  // no keys: the component keeps its bind value
  const double eps = 1e-9 * std::max(1.0, std::abs(e));  // a key this close to an end is that end
  out_times = {0.0};
  out_values = {at_start};
  for (std::size_t k = 0; k < times.size(); ++k) {
    if (!(times[k] > s + eps && times[k] < e - eps)) continue;
    const double t = times[k] - s;
    if (t > out_times.back() && t < e - s) {
      out_times.push_back(t);
      out_values.push_back(values[k]);
    }
  }
  out_times.push_back(e - s);
  out_values.push_back(at_end);
}

}  // namespace

SubClipSpec parse_sub_clip(const std::string& spec) {
  auto bad = [&](const std::string& why) { bad_spec(spec, why); };
  SubClipSpec r;
  r.text = spec;
  const auto eq = spec.find('=');
  if (eq == std::string::npos || eq == 0) bad(kSyntax);
  r.name = spec.substr(0, eq);
  const std::string rest = spec.substr(eq + 1);
  const auto colon = rest.rfind(':');
  if (colon == std::string::npos || colon == 0) bad(kSyntax);
  r.source = rest.substr(0, colon);
  const std::string range = rest.substr(colon + 1);
  std::size_t at = 0;
  char u0 = 0, u1 = 0;
  if (!parse_bound(range, at, r.start, u0) || at >= range.size() || range[at] != '-') bad(kSyntax);
  ++at;
  if (!parse_bound(range, at, r.end, u1) || at != range.size()) bad(kSyntax);
  if (!u0) u0 = u1;  // "168-187t": both in ticks
  if (!u1) u1 = u0;
  r.start_in_ticks = u0 == 't';
  r.end_in_ticks = u1 == 't';
  return r;
}

const Clip& add_sub_clip(Character& c, const SubClipSpec& spec) {
  auto bad = [&](const std::string& why) { bad_spec(spec.text, why); };
  for (const auto& clip : c.clips)
    if (clip.name == spec.name) bad("the character already has a clip named '" + spec.name + "'");
  const Clip* src_ptr = nullptr;
  try {
    src_ptr = &c.clip(spec.source);  // the message lists the clips there are
  } catch (const Error& e) {
    bad(e.what());
  }
  const Clip& src = *src_ptr;
  const double tps = src.ticks_per_second;
  if ((spec.start_in_ticks || spec.end_in_ticks) && !(tps > 0 && std::isfinite(tps)))
    bad("clip '" + src.name + "' states no ticks per second; give the range in seconds");
  const double s = spec.start_in_ticks ? spec.start / tps : spec.start;
  const double e = spec.end_in_ticks ? spec.end / tps : spec.end;
  if (!(e > s)) bad("its end (" + num(e) + " s) is not after its start (" + num(s) + " s)");
  if (s < 0 || e > src.duration * (1 + 1e-9) + 1e-12)
    bad("the range " + num(s) + "-" + num(e) + " s is not inside clip '" + src.name + "' (0-" + num(src.duration) +
        " s" + (tps > 0 ? ", 0-" + num(src.duration * tps) + " ticks" : std::string()) + ")");
  Clip out;
  out.name = spec.name;
  out.ticks_per_second = tps;
  out.duration = e - s;
  const Pose p0 = sample_clip(c, src, s), p1 = sample_clip(c, src, e);
  for (const JointTrack& tr : src.tracks) {
    JointTrack t;
    t.joint = tr.joint;
    const Transform &a = p0[tr.joint], &b = p1[tr.joint];
    cut_keys(tr.translation_times, tr.translations, s, e, a.translation, b.translation, t.translation_times, t.translations);
    cut_keys(tr.rotation_times, tr.rotations, s, e, a.rotation, b.rotation, t.rotation_times, t.rotations);
    cut_keys(tr.scale_times, tr.scales, s, e, a.scale, b.scale, t.scale_times, t.scales);
    if (t.key_count()) out.tracks.push_back(std::move(t));
  }
  c.clips.push_back(std::move(out));
  c.validate("sub-clip '" + spec.name + "'");
  return c.clips.back();
}

void add_sub_clips(Character& c, const std::vector<std::string>& specs) {
  for (const auto& s : specs) add_sub_clip(c, parse_sub_clip(s));
}

std::vector<std::string> sub_clip_names(const std::vector<std::string>& specs) {
  std::vector<std::string> names;
  for (const auto& s : specs) names.push_back(parse_sub_clip(s).name);
  return names;
}

ClipKeys clip_keys(const Clip& clip) {
  std::vector<double> times;
  for (const auto& tr : clip.tracks)
    for (const auto* ts : {&tr.translation_times, &tr.rotation_times, &tr.scale_times})
      times.insert(times.end(), ts->begin(), ts->end());
  std::sort(times.begin(), times.end());
  times.erase(std::unique(times.begin(), times.end()), times.end());
  ClipKeys k;
  k.distinct_times = times.size();
  if (times.empty()) return k;
  k.first = times.front();
  k.last = times.back();
  std::vector<double> gaps;
  for (std::size_t i = 1; i < times.size(); ++i) gaps.push_back(times[i] - times[i - 1]);
  double limit = INFINITY;
  if (gaps.size() >= 2) {
    std::vector<double> sorted = gaps;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    limit = kKeyGapFactor * sorted[sorted.size() / 2];
  }
  double begin = times.front();
  for (std::size_t i = 0; i < gaps.size(); ++i)
    if (gaps[i] > limit) {
      k.ranges.push_back({begin, times[i]});
      begin = times[i + 1];
    }
  k.ranges.push_back({begin, times.back()});
  return k;
}

}  // namespace zhskin
