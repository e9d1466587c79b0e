#include "safety.h"

#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdlib>

#include "vgyro/core/output_file.h"
#include "vgyro/core/record_io.h"

namespace vgyro::tools {
namespace {

volatile std::sig_atomic_t g_interrupt_signal = 0;  // the one flag a signal handler may set

extern "C" void OnInterrupt(int sig) { g_interrupt_signal = sig; }

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

}  // namespace

CLI::Validator FiniteCheck(bool positive) {
  return CLI::Validator(
      [positive](std::string& text) -> std::string {
        errno = 0;
        char* end = nullptr;
        const double v = std::strtod(text.c_str(), &end);
        if (text.empty() || end == text.c_str() || *end != '\0') return "'" + text + "' is not a number";
        if (errno == ERANGE && std::abs(v) > 1.0) return "'" + text + "' is beyond the range of a double";
        if (!std::isfinite(v)) return "'" + text + "' is not a finite number";
        if (positive ? !(v > 0) : !(v >= 0)) return "'" + text + "' must be " + (positive ? "> 0" : ">= 0");
        return {};
      },
      positive ? "FINITE > 0" : "FINITE >= 0");
}

const CLI::Validator FiniteNonNegative = FiniteCheck(false);
const CLI::Validator FinitePositive = FiniteCheck(true);

Status CheckDistinctPaths(const std::vector<NamedPath>& inputs, const std::vector<NamedPath>& outputs) {
  std::vector<NamedPath> ins, outs;
  for (const auto& p : inputs) {
    if (p.path.empty() || p.path == "-") continue;
    ins.push_back(p);
    ins.push_back({p.option + " (its sidecar)", SidecarPath(p.path)});
  }
  for (const auto& p : outputs) {
    if (p.path.empty() || p.path == "-") continue;
    outs.push_back(p);
    if (EndsWith(p.path, ".bin") || EndsWith(p.path, ".bin.gz")) {
      outs.push_back({p.option + " (its sidecar)", SidecarPath(p.path)});
    }
  }
  for (size_t i = 0; i < outs.size(); ++i) {
    for (const auto& in : ins) {
      if (SameFile(outs[i].path, in.path)) {
        return InvalidArgumentError(outs[i].option + " " + outs[i].path + " is the same file as the " + in.option +
                                    " " + in.path + ": refusing to overwrite an input");
      }
    }
    for (size_t k = 0; k < i; ++k) {
      if (SameFile(outs[i].path, outs[k].path)) {
        return InvalidArgumentError(outs[k].option + " and " + outs[i].option + " name the same file " +
                                    outs[i].path + ": one would overwrite the other");
      }
    }
  }
  return OkStatus();
}

Status CheckChunkMemory(const std::string& option, long long epochs, int gyros) {
  if (epochs < 1 || gyros < 1) return InvalidArgumentError(option + ": must be >= 1");
  if (epochs > kChunkBytesLimit / 8 / gyros) {
    return InvalidArgumentError(option + " " + std::to_string(epochs) + " with " + std::to_string(gyros) +
                                " gyros needs " + std::to_string(epochs) + " x " + std::to_string(gyros) +
                                " x 8 bytes, more than the 1 GiB limit of one chunk; use a smaller " + option);
  }
  return OkStatus();
}

void InstallInterruptHandler() {
  struct sigaction sa {};
  sa.sa_handler = OnInterrupt;
  sigemptyset(&sa.sa_mask);
  // Reads and writes continue (the loop polls the flag between chunks); a second signal acts as usual.
  sa.sa_flags = SA_RESTART | SA_RESETHAND;
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGTERM, &sa, nullptr);
}

int InterruptSignal() { return static_cast<int>(g_interrupt_signal); }

Status WithMemoryFlag(const Status& status) {
  const std::string api = "ReadOptions::max_record_bytes";
  std::string msg = status.message();
  const size_t at = msg.find(api);
  if (status.ok() || at == std::string::npos) return status;
  msg.replace(at, api.size(), "--max-memory MIB raises it");
  return Status(status.code(), msg);
}

}  // namespace vgyro::tools
