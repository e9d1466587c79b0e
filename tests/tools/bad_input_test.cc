// The bad-input matrix (docs/bad_input.md): every row of the table is one case here. Each runs the
// built `vgyro` executable (VGYRO_EXE) on a file written by the test and checks the exit status and
// that standard error names the file (and line, where there is one) and says what is wrong.
// Keep this list and the table in docs/bad_input.md in the same order.
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <ostream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace {

struct File {
  std::string name;
  std::string bytes;
};

struct Case {
  const char* id;                       // test name, also the row key in docs/bad_input.md
  std::vector<File> files;              // written into a fresh directory first
  std::string args;                     // after "vgyro"; run inside that directory
  int exit_code;                        // expected
  std::vector<std::string> stderr_has;  // substrings expected on standard error
};

const char kGoodModel[] =
    R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":["a","b"],)"
    R"("R_rad2_per_s":[[1e-6,0],[0,2e-6]],"Q_rad2_per_s3":[[1e-10,0],[0,2e-10]]})";

// A model file whose R and Q (and optionally other keys) are replaced.
std::string Model(const std::string& r, const std::string& q, const std::string& head =
                      R"("format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":["a","b"])") {
  return "{" + head + R"(,"R_rad2_per_s":)" + r + R"(,"Q_rad2_per_s3":)" + q + "}";
}
const char kR[] = "[[1e-6,0],[0,2e-6]]";
const char kQ[] = "[[1e-10,0],[0,2e-10]]";

std::string Gzip(const std::string& text) {
  const std::string tmp = ::testing::TempDir() + "vgyro_badin_gz_" + std::to_string(::getpid());
  { std::ofstream(tmp, std::ios::binary) << text; }
  const std::string cmd = "gzip -c -n '" + tmp + "' > '" + tmp + ".gz'";
  if (std::system(cmd.c_str()) != 0) return {};
  std::ifstream in(tmp + ".gz", std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  std::remove(tmp.c_str());
  std::remove((tmp + ".gz").c_str());
  return ss.str();
}

// 400 epochs at 100 Hz of two gyros: a valid record, too short for what some commands need.
std::string GoodCsv(int rows = 400) {
  std::string s = "t_s,g0,g1\n";
  unsigned x = 12345;
  for (int k = 0; k < rows; ++k) {
    x = x * 1103515245u + 12345u;
    char line[96];
    std::snprintf(line, sizeof line, "%.2f,%.6e,%.6e\n", k * 0.01, ((x >> 8) % 1000) * 1e-6, ((x >> 4) % 777) * 1e-6);
    s += line;
  }
  return s;
}

std::string Doubles(int n, double v) {
  std::string s(static_cast<size_t>(n) * 8, '\0');
  for (int i = 0; i < n; ++i) std::memcpy(&s[static_cast<size_t>(i) * 8], &v, 8);
  return s;
}

const char kThreeGyroModel[] =
    R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":["a","b","c"],)"
    R"("R_rad2_per_s":[[1e-6,0,0],[0,1e-6,0],[0,0,1e-6]],"Q_rad2_per_s3":[[1e-10,0,0],[0,1e-10,0],[0,0,1e-10]]})";
const char kSidecar2[] = R"({"sample_period_s": 0.01, "gyros": ["a", "b"]})";

std::vector<Case> Cases() {
  const std::string sim = "simulate --samples 10 -q -o out.csv --model ";
  const std::string cal = "calibrate -q -o model.json ";
  const std::string gz = Gzip(GoodCsv());
  std::vector<Case> c = {
      // ---- command line ----
      {"NoSubcommand", {}, "", 2, {"A subcommand is required"}},
      {"UnknownOption", {{"m.json", kGoodModel}}, sim + "m.json --bogus", 2, {"--bogus"}},
      {"NonNumericOptionValue", {{"m.json", kGoodModel}}, "simulate --samples abc -o out.csv --model m.json", 2,
       {"--samples", "abc"}},
      {"OptionOutOfRange", {{"m.json", kGoodModel}}, "simulate --samples 0 -o out.csv --model m.json", 2,
       {"--samples"}},
      {"BadRateProfile", {{"m.json", kGoodModel}}, sim + "m.json --rate sin:1", 2, {"--rate", "sin:1"}},
      {"MissingRequiredOption", {}, "simulate --samples 10 -o out.csv", 2, {"--model"}},
      {"MissingModelFile", {}, sim + "nope.json", 3, {"nope.json", "cannot open"}},
      {"UnwritableOutput", {{"m.json", kGoodModel}}, "simulate --samples 10 -q --model m.json -o no/such/dir/o.csv", 3,
       {"no/such/dir/o.csv", "cannot open for writing"}},
      // ---- model JSON (through simulate --model) ----
      {"ModelNotJson", {{"m.json", "this is not json"}}, sim + "m.json", 3, {"m.json", "not valid JSON"}},
      {"ModelTruncated", {{"m.json", R"({"format": "vgyro-model", "version": 1, "sample_period_s")"}}, sim + "m.json",
       3, {"m.json", "not valid JSON"}},
      {"ModelWrongFormat", {{"m.json", Model(kR, kQ, R"("format":"other","version":1,"sample_period_s":0.01)")}},
       sim + "m.json", 3, {"m.json", "\"format\" must be \"vgyro-model\""}},
      {"ModelWrongVersion", {{"m.json", Model(kR, kQ, R"("format":"vgyro-model","version":2,"sample_period_s":0.01)")}},
       sim + "m.json", 3, {"m.json", "version"}},
      {"ModelMissingR", {{"m.json", R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"Q_rad2_per_s3":[[1]]})"}},
       sim + "m.json", 3, {"m.json", "missing key \"R_rad2_per_s\""}},
      {"ModelMissingPeriod", {{"m.json", Model(kR, kQ, R"("format":"vgyro-model","version":1)")}}, sim + "m.json", 3,
       {"m.json", "sample_period_s"}},
      {"ModelNonPositivePeriod", {{"m.json", Model(kR, kQ, R"("format":"vgyro-model","version":1,"sample_period_s":-1)")}},
       sim + "m.json", 3, {"m.json", "sample period must be finite and > 0"}},
      {"ModelNotPsd", {{"m.json", Model(kR, "[[1e-10,3e-10],[3e-10,2e-10]]")}}, sim + "m.json", 3,
       {"m.json", "Q_rad2_per_s3 is not positive semidefinite"}},
      {"ModelAsymmetric", {{"m.json", Model("[[1e-6,5e-7],[0,2e-6]]", kQ)}}, sim + "m.json", 3,
       {"m.json", "R_rad2_per_s is not symmetric", "[0][1]"}},
      {"ModelWrongDims", {{"m.json", Model(kR, "[[1e-10,0,0],[0,2e-10,0],[0,0,1e-10]]")}}, sim + "m.json", 3,
       {"m.json", "Q_rad2_per_s3 is 3 x 3, expected 2 x 2"}},
      {"ModelRaggedRow", {{"m.json", Model("[[1e-6,0],[0]]", kQ)}}, sim + "m.json", 3, {"m.json", "row 1"}},
      {"ModelNamesMismatch",
       {{"m.json", Model(kR, kQ, R"("format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":["a","b","c"])")}},
       sim + "m.json", 3, {"m.json", "2 gyros but 3 names"}},
      {"ModelNullEntry", {{"m.json", Model("[[1e-6,0],[0,null]]", kQ)}}, sim + "m.json", 3,
       {"m.json", "[1][1] is not a number"}},
      {"ModelNaNLiteral", {{"m.json", Model("[[1e-6,0],[0,NaN]]", kQ)}}, sim + "m.json", 3, {"m.json", "not valid JSON"}},
      {"ModelNumberOverflow", {{"m.json", Model("[[1e-6,0],[0,1e999]]", kQ)}}, sim + "m.json", 3,
       {"m.json", "number overflow"}},
      // ---- CSV records (through calibrate) ----
      {"CsvMissingFile", {}, cal + "nope.csv", 3, {"nope.csv", "cannot open"}},
      {"CsvEmptyFile", {{"r.csv", ""}}, cal + "r.csv", 4, {"r.csv", "empty file"}},
      {"CsvHeaderOnly", {{"r.csv", "t_s,g0,g1\n"}}, cal + "r.csv", 4, {"r.csv:1", "header only"}},
      {"CsvNonNumeric", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.01,x,2\n"}}, cal + "r.csv", 3, {"r.csv:3", "'x' is not a number"}},
      {"CsvEmptyCell", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.01,,2\n"}}, cal + "r.csv", 3, {"r.csv:3", "empty cell"}},
      {"CsvWrongColumnCount", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.01,1\n"}}, cal + "r.csv", 3,
       {"r.csv:3", "expected 3 columns, found 2"}},
      {"CsvNaN", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.01,nan,2\n"}}, cal + "r.csv", 3, {"r.csv:3", "non-finite value 'nan'"}},
      {"CsvInf", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.01,1,-inf\n"}}, cal + "r.csv", 3, {"r.csv:3", "non-finite value '-inf'"}},
      {"CsvTimeBackwards", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.02,1,2\n0.01,1,2\n"}}, cal + "r.csv", 3,
       {"r.csv:4", "time goes backwards"}},
      {"CsvDuplicateTime", {{"r.csv", "t_s,g0,g1\n0,1,2\n0.01,1,2\n0.01,1,2\n"}}, cal + "r.csv", 3,
       {"r.csv:4", "duplicate time stamp"}},
      {"CsvDuplicateColumnName", {{"r.csv", "t_s,g0,g0\n0,1,2\n0.01,1,2\n"}}, cal + "r.csv", 3,
       {"r.csv:1", "'g0' appears twice"}},
      {"CsvControlCharInName", {{"r.csv", std::string("t_s,g\0x,g1\n0,1,2\n0.01,1,2\n", 26)}}, cal + "r.csv", 3,
       {"r.csv:1", "column 2 name 'g\\x00x' contains a quote or a control character"}},
      {"CsvNoTimeNoRate", {{"r.csv", "g0,g1\n1,2\n3,4\n"}}, cal + "r.csv", 3, {"r.csv", "no time column"}},
      {"CsvUnknownColumn", {{"r.csv", GoodCsv()}}, cal + "r.csv --columns g0,zz", 3, {"r.csv", "no gyro column named 'zz'"}},
      {"CsvRateDisagreesWithTime", {{"r.csv", GoodCsv()}}, cal + "r.csv --sample-rate 50", 3,
       {"r.csv", "--sample-rate 50"}},
      {"GzipTruncated", {{"r.csv.gz", gz.substr(0, gz.size() / 2)}}, cal + "r.csv.gz", 3,
       {"r.csv.gz", "corrupt or truncated gzip"}},
      {"GzipCorrupt", {{"r.csv.gz", gz.substr(0, 40) + std::string(64, '\x55') + gz.substr(104)}}, cal + "r.csv.gz", 3,
       {"r.csv.gz", "gzip"}},
      // ---- binary records and their sidecar (through calibrate) ----
      {"BinarySizeMismatch", {{"r.bin", std::string(20, '\0')}, {"r.bin.json", kSidecar2}}, cal + "r.bin", 3,
       {"r.bin", "not a multiple of 8 * 2"}},
      {"BinaryMissingSidecar", {{"r.bin", Doubles(4, 0.0)}}, cal + "r.bin", 3, {"r.bin.json", "missing sidecar"}},
      {"BinarySidecarNotJson", {{"r.bin", Doubles(4, 0.0)}, {"r.bin.json", R"({"sample_period_s": 0.01)"}}, cal + "r.bin",
       3, {"r.bin.json", "not valid JSON"}},
      {"BinarySidecarMissingGyros", {{"r.bin", Doubles(4, 0.0)}, {"r.bin.json", R"({"sample_period_s": 0.01})"}},
       cal + "r.bin", 3, {"r.bin.json", "missing key \"gyros\""}},
      {"BinarySidecarMissingPeriod", {{"r.bin", Doubles(4, 0.0)}, {"r.bin.json", R"({"gyros": ["a", "b"]})"}},
       cal + "r.bin", 3, {"r.bin.json", "sample_period_s"}},
      {"BinarySidecarBadPeriod", {{"r.bin", Doubles(4, 0.0)}, {"r.bin.json", R"({"sample_period_s": -1, "gyros": ["a", "b"]})"}},
       cal + "r.bin", 3, {"r.bin.json", "must be a finite number > 0"}},
      {"BinaryNaN", {{"r.bin", Doubles(6, std::nan(""))}, {"r.bin.json", kSidecar2}}, cal + "r.bin", 3,
       {"r.bin", "epoch 0"}},
      // ---- the data cannot support the result ----
      {"CalibrateRecordTooShort", {{"r.csv", GoodCsv(400)}}, cal + "r.csv", 4,
       {"too short to identify rate random walk", "N = 400"}},
      // ---- fuse / compare ----
      {"FuseUnknownFuser", {{"r.csv", GoodCsv()}, {"m.json", kGoodModel}},
       "fuse r.csv --model m.json --fuser bogus -o f.csv", 2, {"--fuser", "bogus"}},
      // Columns are matched by name (tools/column_match.h): the record's g0, g1 are not the model's a, b, c.
      {"FuseGyroNamesMissing", {{"r.csv", GoodCsv()}, {"m3.json", kThreeGyroModel}},
       "fuse r.csv --model m3.json -o f.csv", 3, {"r.csv", "no columns a, b, c of the model's gyros", "--match position"}},
      {"CompareGyroNamesMissing", {{"r.csv", GoodCsv()}, {"m3.json", kThreeGyroModel}},
       "compare r.csv --model m3.json --json c.json", 3, {"no columns a, b, c of the model's gyros", "--match position"}},
      {"FuseGyroCountMismatch", {{"r.csv", GoodCsv()}, {"m3.json", kThreeGyroModel}},
       "fuse r.csv --model m3.json --match position -o f.csv", 3, {"r.csv", "2 gyro columns", "m3.json has 3"}},
      {"CompareGyroCountMismatch", {{"r.csv", GoodCsv()}, {"m3.json", kThreeGyroModel}},
       "compare r.csv --model m3.json --match position --json c.json", 3, {"the record has 2 gyros but the model has 3"}},
      {"FuseSingularQWithOlc", {{"r.csv", GoodCsv()}, {"m.json", Model(kR, "[[1e-10,1e-10],[1e-10,1e-10]]")}},
       "fuse r.csv --model m.json --match position --skip-noise-check --fuser olc -o f.csv", 4, {"Q is singular", "olc-pinv or olc-reg"}},
  };
  return c;
}

// gtest prints the parameter of a failing case: the command, not its bytes.
void PrintTo(const Case& c, std::ostream* os) { *os << c.id << ": vgyro " << c.args; }

class BadInput : public ::testing::TestWithParam<Case> {};

TEST_P(BadInput, ExitCodeAndMessage) {
  const Case& c = GetParam();
  const std::string dir = ::testing::TempDir() + "vgyro_badin_" + std::to_string(::getpid()) + "_" + c.id;
  ASSERT_EQ(std::system(("rm -rf '" + dir + "' && mkdir -p '" + dir + "'").c_str()), 0);
  for (const File& f : c.files) {
    std::ofstream out(dir + "/" + f.name, std::ios::binary);
    out << f.bytes;
    ASSERT_TRUE(out.good()) << f.name;
  }
  const std::string cmd = "cd '" + dir + "' && '" VGYRO_EXE "' " + c.args + " >stdout.txt 2>stderr.txt";
  const int raw = std::system(cmd.c_str());
  ASSERT_TRUE(WIFEXITED(raw)) << "vgyro did not exit normally (signal?): " << cmd;
  const int rc = WEXITSTATUS(raw);
  std::ifstream in(dir + "/stderr.txt");
  std::stringstream ss;
  ss << in.rdbuf();
  const std::string err = ss.str();
  // What the user sees, in the test log (docs/bad_input.md quotes it).
  std::cout << "[ stderr   ] " << c.id << " (exit " << rc << "): " << err.substr(0, err.find('\n')) << "\n";
  EXPECT_EQ(rc, c.exit_code) << "vgyro " << c.args << "\nstderr:\n" << err;
  for (const std::string& s : c.stderr_has) {
    EXPECT_NE(err.find(s), std::string::npos) << "stderr lacks \"" << s << "\": vgyro " << c.args << "\nstderr:\n" << err;
  }
  EXPECT_EQ(err.find("terminate called"), std::string::npos) << err;
  std::system(("rm -rf '" + dir + "'").c_str());
}

INSTANTIATE_TEST_SUITE_P(Matrix, BadInput, ::testing::ValuesIn(Cases()),
                         [](const ::testing::TestParamInfo<Case>& info) { return std::string(info.param.id); });

}  // namespace
