// Progress reporting for long offline jobs (bake, fit, eval): a one-line bar with rate
// and ETA, redrawn on a terminal at most 10 times a second; silent when disabled (CI,
// pipes). Thread-safe: workers call advance() from any thread.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

namespace zhskin {

class Progress {
 public:
  // enabled: draw on stderr; usually "stderr is a terminal and CI is unset".
  Progress(std::string label, std::uint64_t total, bool enabled);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void advance(std::uint64_t n = 1);
  void finish();  // draws the final state and a newline (once)
  std::uint64_t done() const { return done_.load(); }
  double elapsed_seconds() const;

  // "1h02m", "3m05s", "12.3s": used for the ETA.
  static std::string format_duration(double seconds);

  // True when stderr is a terminal and the CI variable is unset (or "0"/"false").
  static bool terminal_default();

 private:
  void draw(bool final);

  std::string label_;
  std::uint64_t total_;
  bool enabled_;
  bool finished_ = false;
  std::atomic<std::uint64_t> done_{0};
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  std::mutex mutex_;
};

}  // namespace zhskin
