// The vgyro command line: the app, its guards and its error mapping (see cli_main.h).
#include "cli_main.h"

#include <fcntl.h>
#include <unistd.h>

#include <csignal>
#include <cstring>
#include <iostream>
#include <new>
#include <string>

#include <nlohmann/json.hpp>

#include "cli_messages.h"
#include "commands.h"

namespace vgyro::tools {

int ReportError(const Status& status) {
  // The library names API fields (ReadOptions::sample_rate_hz); the user sees the flags (cli_messages.h).
  std::cerr << "vgyro: error: " << CliMessage(status.message()) << "\n";
  switch (status.code()) {
    case StatusCode::kOk: return kExitOk;
    case StatusCode::kOutOfRange: return kExitUnsupported;
    case StatusCode::kInternal: return 1;
    default: return kExitBadInput;
  }
}

namespace {

// A closed standard stream would be reused by the next open(2), and output meant for stdout would land in
// an output file. Closed 0/1/2 are reopened on /dev/null: read-only for stdout, so that every write to it
// fails (and is reported) instead of vanishing.
void GuardStandardStreams() {
  const int modes[3] = {O_RDONLY, O_RDONLY, O_WRONLY};
  for (int fd = 0; fd < 3; ++fd) {
    if (::fcntl(fd, F_GETFD) == -1 && errno == EBADF) {
      const int got = ::open("/dev/null", modes[fd]);
      if (got >= 0 && got != fd) {
        ::dup2(got, fd);
        ::close(got);
      }
    }
  }
}

}  // namespace

void BuildApp(CLI::App& app, int* result) {
  app.require_subcommand(1);
  app.set_version_flag("--version", "vgyro 0.1.0");
  RegisterSimulate(app, result);
  RegisterDemo(app, result);
  RegisterCompare(app, result);
  RegisterAllan(app, result);
  RegisterCalibrate(app, result);
  RegisterFuse(app, result);
  RegisterAlign(app, result);
  RegisterPlan(app, result);
  RegisterValidate(app, result);   // cmd_validate.cc
}

Status CheckSubcommandName(CLI::App& app, int argc, const char* const* argv) {
  for (int i = 1; i < argc; ++i) {
    const std::string w = argv[i];
    if (!w.empty() && w[0] == '-') continue;
    for (const CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) {
      if (sub->check_name(w)) return OkStatus();
    }
    return InvalidArgumentError("unknown subcommand '" + w +
                                "' (subcommands: simulate, demo, compare, allan, calibrate, fuse, align, plan, validate; see vgyro --help)");
  }
  return OkStatus();
}

int Main(int argc, char** argv) {
  GuardStandardStreams();
  // A closed pipe is a write error (EPIPE) reported with a message, not a silent death by SIGPIPE.
  std::signal(SIGPIPE, SIG_IGN);
  // Past a file size limit (ulimit -f) a write fails with EFBIG and is reported, instead of SIGXFSZ.
  std::signal(SIGXFSZ, SIG_IGN);
  CLI::App app{"vgyro: a reduced-drift virtual gyro from an array of gyros (Vaccaro & Zaki, Sensors 2017)"};
  int result = 0;
  BuildApp(app, &result);
  // The first word that is not an option must name a subcommand, also with --help (CLI11 would print the
  // main help and exit 0 for `vgyro NOSUCH --help`).
  if (Status s = CheckSubcommandName(app, argc, argv); !s.ok()) {
    std::cerr << "vgyro: error: " << s.message() << "\n";
    return kExitUsage;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    if (rc == 0) result = 0;
    else return kExitUsage;
  } catch (const std::bad_alloc&) {
    std::cerr << "vgyro: error: out of memory: the input needs more memory than this machine allows (the limits "
                 "and how to stream large records are in docs/bad_input.md)\n";
    return kExitBadInput;
  } catch (const std::length_error& e) {
    std::cerr << "vgyro: error: out of memory: a size computed from the input is too large (" << e.what() << ")\n";
    return kExitBadInput;
  } catch (const nlohmann::json::exception& e) {
    std::cerr << "vgyro: error: bad JSON content: " << e.what() << "\n";
    return kExitBadInput;
  } catch (const std::exception& e) {
    std::cerr << "vgyro: internal error: " << e.what() << "\n";
    return 1;
  }
  // Output written through std::cout (tables, models to '-') is checked here once more.
  std::cout.flush();
  if (!std::cout) {
    std::cerr << "vgyro: error: <stdout>: write failed (closed, full, or a broken pipe): the output is incomplete\n";
    return result != 0 ? result : kExitBadInput;
  }
  return result;
}

}  // namespace vgyro::tools
