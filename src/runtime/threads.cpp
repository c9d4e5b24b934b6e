#include "zhskin/runtime/threads.hpp"

#include <tbb/global_control.h>
#include <tbb/info.h>
#include <tbb/task_arena.h>

#include <algorithm>

namespace zhskin {

std::size_t threads_available() {
  const std::size_t arena = std::size_t(std::max(1, tbb::this_task_arena::max_concurrency()));
  const std::size_t limit = tbb::global_control::active_value(tbb::global_control::max_allowed_parallelism);
  return std::max<std::size_t>(1, std::min(arena, limit));
}

std::size_t ranges_for(std::size_t items, std::size_t per_range) {
  return std::max<std::size_t>(1, std::min(threads_available(), items / std::max<std::size_t>(per_range, 1)));
}

struct ThreadLimit::Control {
  explicit Control(std::size_t n) : gc(tbb::global_control::max_allowed_parallelism, n) {}
  tbb::global_control gc;
};

ThreadLimit::ThreadLimit(int threads) {
  const int all = std::max(1, tbb::info::default_concurrency());
  threads_ = threads > 0 ? threads : all;
  if (threads > 0) control_ = std::make_unique<Control>(std::size_t(threads));
}

ThreadLimit::~ThreadLimit() = default;

}  // namespace zhskin
