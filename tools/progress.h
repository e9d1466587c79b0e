// tools/progress.h: progress messages on standard error for steps that can take a while.
//
// Results go to files or standard output; progress never does. A Progress prints nothing for a
// step that finishes within `quiet_s` (default 2 s); after that it reports the fraction done and
// an estimate of the time left, at most every 0.5 s on a terminal (updated in place) and every
// 5 s otherwise (one line each, so logs stay short). Stage() prints a one-line step message.
//
// Example:
//   Progress p("simulating", n_total);
//   for (...) { ...; p.Update(done); }
//   p.Done();
#ifndef VGYRO_TOOLS_PROGRESS_H_
#define VGYRO_TOOLS_PROGRESS_H_

#include <chrono>
#include <cstdint>
#include <string>

namespace vgyro::tools {

class Progress {
 public:
  // total <= 0: unknown total (then only elapsed time and count are shown).
  Progress(std::string what, std::int64_t total, bool enabled = true, double quiet_s = 2.0);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void Update(std::int64_t done);
  // Ends the line if anything was printed, with the elapsed time.
  void Done();

  // "vgyro: <message>" on stderr (when enabled).
  static void Stage(const std::string& message, bool enabled = true);

 private:
  using Clock = std::chrono::steady_clock;
  double Elapsed() const;
  std::string what_;
  std::int64_t total_;
  bool enabled_;
  double quiet_s_;
  bool tty_;
  bool printed_ = false;
  bool done_ = false;
  Clock::time_point start_;
  double last_print_s_ = -1e9;
};

}  // namespace vgyro::tools

#endif  // VGYRO_TOOLS_PROGRESS_H_
