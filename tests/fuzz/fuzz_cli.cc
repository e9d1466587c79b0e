// libFuzzer target: the command line (tools/cli_main.h) and the option-value parsers behind it.
// Input: arguments separated by '\n' (at most 24, each at most 200 bytes). The app is the one the
// executable builds, with every subcommand's action replaced by a no-op, so that parsing and validation
// run but no file is read or written. Then each argument is also given to MakeScales (--taus) and
// RateProfile::Parse (--rate) directly.
// Properties: no crash, no sanitizer report, no exception other than CLI11's parse errors; an accepted
// scale list is sorted, unique, >= 1 and fits the record (m <= N / 2); unknown first words are refused.
#include <cstddef>
#include <cstdint>
#include <exception>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "cli_main.h"
#include "fuzz_util.h"
#include "vgyro/allan/allan.h"
#include "vgyro/models/simulator.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  std::vector<std::string> args = {"vgyro"};
  std::string cur;
  for (size_t i = 0; i < size && args.size() < 25; ++i) {
    const char c = static_cast<char>(data[i]);
    if (c == '\n') {
      args.push_back(cur);
      cur.clear();
    } else if (cur.size() < 200) {
      cur += c;
    }
  }
  if (!cur.empty() && args.size() < 25) args.push_back(cur);
  std::vector<const char*> argv;
  for (const auto& a : args) argv.push_back(a.c_str());

  CLI::App app{"vgyro"};
  int result = 0;
  vgyro::tools::BuildApp(app, &result);
  bool ran = false;
  for (CLI::App* sub : app.get_subcommands([](CLI::App*) { return true; })) sub->callback([&ran]() { ran = true; });
  const vgyro::Status name = vgyro::tools::CheckSubcommandName(app, static_cast<int>(argv.size()), argv.data());
  if (name.ok()) {
    try {
      app.parse(static_cast<int>(argv.size()), const_cast<char**>(argv.data()));
    } catch (const CLI::ParseError&) {
      // a usage error: fine
    } catch (const std::exception& e) {
      FUZZ_CHECK(false, std::string("exception escaped the parser: ") + e.what());
    }
  } else {
    FUZZ_CHECK(!name.message().empty(), "refusal without a message");
  }

  const std::int64_t n = 1 + (size > 0 ? static_cast<std::int64_t>(data[0]) * 4099 : 0);
  for (size_t i = 1; i < args.size(); ++i) {
    for (auto est : {vgyro::AllanEstimator::kOverlapping, vgyro::AllanEstimator::kNonOverlapping}) {
      auto m = vgyro::MakeScales(args[i], n, est);
      if (!m.ok()) continue;
      FUZZ_CHECK(!m->empty(), "empty scale list accepted");
      for (size_t k = 0; k < m->size(); ++k) {
        FUZZ_CHECK((*m)[k] >= 1 && (*m)[k] <= n / 2, "scale outside 1 .. N/2: " + std::to_string((*m)[k]));
        FUZZ_CHECK(k == 0 || (*m)[k] > (*m)[k - 1], "scales not sorted and unique");
      }
    }
    (void)vgyro::RateProfile::Parse(args[i]);
  }
  return 0;
}
