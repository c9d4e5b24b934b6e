#include "zhskin/offline/progress.hpp"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace zhskin {

Progress::Progress(std::string label, std::uint64_t total, bool enabled)
    : label_(std::move(label)), total_(total), enabled_(enabled), start_(std::chrono::steady_clock::now()) {
  last_draw_ = start_ - std::chrono::seconds(1);
}

Progress::~Progress() {
  if (enabled_ && !finished_) std::fputc('\n', stderr);
}

double Progress::elapsed_seconds() const {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
}

std::string Progress::format_duration(double s) {
  char buf[32];
  if (!std::isfinite(s) || s < 0) return "?";
  if (s < 60) {
    std::snprintf(buf, sizeof buf, "%.1fs", s);
  } else if (s < 3600) {
    std::snprintf(buf, sizeof buf, "%dm%02ds", int(s) / 60, int(s) % 60);
  } else {
    std::snprintf(buf, sizeof buf, "%dh%02dm", int(s) / 3600, (int(s) % 3600) / 60);
  }
  return buf;
}

bool Progress::terminal_default() {
  const char* ci = std::getenv("CI");
  if (ci && *ci && std::string(ci) != "0" && std::string(ci) != "false") return false;
  return ::isatty(STDERR_FILENO) == 1;
}

void Progress::advance(std::uint64_t n) {
  done_ += n;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  std::unique_lock lock(mutex_, std::try_to_lock);
  if (!lock.owns_lock() || now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  draw(false);
}

void Progress::finish() {
  if (finished_) return;
  std::lock_guard lock(mutex_);
  if (enabled_) {
    draw(true);
    std::fputc('\n', stderr);
  }
  finished_ = true;
}

void Progress::draw(bool final) {
  const std::uint64_t d = std::min(done_.load(), total_);
  const double frac = total_ ? double(d) / double(total_) : 1.0;
  const double el = elapsed_seconds();
  const double eta = frac > 0 ? el * (1 - frac) / frac : NAN;
  constexpr int kWidth = 30;
  const int filled = int(frac * kWidth);
  std::string bar(filled, '#');
  bar.resize(kWidth, '.');
  std::fprintf(stderr, "\r%s [%s] %3d%% %llu/%llu  %s  %s %s\x1b[K", label_.c_str(), bar.c_str(), int(frac * 100),
               (unsigned long long)d, (unsigned long long)total_, format_duration(el).c_str(),
               final ? "done" : "ETA", final ? "" : format_duration(eta).c_str());
  std::fflush(stderr);
}

}  // namespace zhskin
