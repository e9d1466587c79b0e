#include "progress.h"

#include <unistd.h>

#include <cstdio>
#include <utility>

namespace vgyro::tools {

Progress::Progress(std::string what, std::int64_t total, bool enabled, double quiet_s)
    : what_(std::move(what)),
      total_(total),
      enabled_(enabled),
      quiet_s_(quiet_s),
      tty_(isatty(STDERR_FILENO) != 0),
      start_(Clock::now()) {}

Progress::~Progress() { Done(); }

double Progress::Elapsed() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }

void Progress::Update(std::int64_t done) {
  if (!enabled_ || done_) return;
  const double t = Elapsed();
  if (t < quiet_s_) return;
  const double every = tty_ ? 0.5 : 5.0;
  if (t - last_print_s_ < every) return;
  last_print_s_ = t;
  if (total_ > 0) {
    const double f = static_cast<double>(done) / static_cast<double>(total_);
    const double left = f > 0 ? t * (1.0 - f) / f : 0.0;
    std::fprintf(stderr, "%svgyro: %s %5.1f %% (%.0f s elapsed, about %.0f s left)%s", tty_ ? "\r" : "", what_.c_str(),
                 100.0 * f, t, left, tty_ ? "   " : "\n");
  } else {
    std::fprintf(stderr, "%svgyro: %s %lld (%.0f s elapsed)%s", tty_ ? "\r" : "", what_.c_str(),
                 static_cast<long long>(done), t, tty_ ? "   " : "\n");
  }
  std::fflush(stderr);
  printed_ = true;
}

void Progress::Done() {
  if (done_) return;
  done_ = true;
  if (!enabled_ || !printed_) return;
  std::fprintf(stderr, "%svgyro: %s done in %.1f s%s\n", tty_ ? "\r" : "", what_.c_str(), Elapsed(),
               tty_ ? "                              " : "");
  std::fflush(stderr);
}

void Progress::Stage(const std::string& message, bool enabled) {
  if (!enabled) return;
  std::fprintf(stderr, "vgyro: %s\n", message.c_str());
  std::fflush(stderr);
}

}  // namespace vgyro::tools
