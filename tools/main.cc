// vgyro: command-line tool. See INTERFACES.md and README.md.
#include <iostream>

#include "commands.h"

namespace vgyro::tools {

int ReportError(const Status& status) {
  std::cerr << "vgyro: error: " << status.message() << "\n";
  switch (status.code()) {
    case StatusCode::kOk: return kExitOk;
    case StatusCode::kOutOfRange: return kExitUnsupported;
    case StatusCode::kInternal: return 1;
    default: return kExitBadInput;
  }
}

}  // namespace vgyro::tools

int main(int argc, char** argv) {
  CLI::App app{"vgyro: a reduced-drift virtual gyro from an array of gyros (Vaccaro & Zaki, Sensors 2017)"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "vgyro 0.1.0");
  int result = 0;
  vgyro::tools::RegisterSimulate(app, &result);
  vgyro::tools::RegisterDemo(app, &result);
  vgyro::tools::RegisterCompare(app, &result);
  vgyro::tools::RegisterAllan(app, &result);
  vgyro::tools::RegisterCalibrate(app, &result);
  vgyro::tools::RegisterFuse(app, &result);
  vgyro::tools::RegisterPlan(app, &result);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);
    return rc == 0 ? 0 : vgyro::tools::kExitUsage;
  }
  return result;
}
