// How many threads zhskin's parallel loops use: one place for the count (the shading's block
// ranges, a crowd's characters, the bake's waves) and for the limit every front end sets
// (`--threads T`, Python's threads=T).
#pragma once

#include <cstddef>
#include <memory>

namespace zhskin {

// The threads a parallel loop may use now: oneTBB's arena, as limited by a live ThreadLimit
// (or any tbb::global_control); at least 1.
std::size_t threads_available();

// threads_available(), at most one range per `per_range` items (at least two blocks per range
// in the shading, two characters in a crowd), at least 1.
std::size_t ranges_for(std::size_t items, std::size_t per_range);

// For its lifetime, at most `threads` threads in every zhskin loop (0: every core).
class ThreadLimit {
 public:
  explicit ThreadLimit(int threads);
  ~ThreadLimit();
  ThreadLimit(const ThreadLimit&) = delete;
  ThreadLimit& operator=(const ThreadLimit&) = delete;
  int threads() const { return threads_; }  // what the loops get: the limit, or every core

 private:
  struct Control;
  std::unique_ptr<Control> control_;
  int threads_ = 1;
};

}  // namespace zhskin
