// The standing attack suite (issue 14, docs/bad_input.md "Attacks"): one or more cases per class of
// failure found by an attacker, each run through the built `vgyro` executable.
//   1 integer parsing and overflow, 2 uncaught exceptions and unbounded allocations, 3 data loss,
//   4 inputs wrongly accepted.
// Every case asserts that vgyro exits normally (no signal, status < 128), with the expected status, and
// says what is wrong on standard error; the data-loss cases also check the files left behind.
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

namespace {

namespace fs = std::filesystem;

const char kModel2[] =
    R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":["a","b"],)"
    R"("R_rad2_per_s":[[1e-6,0],[0,2e-6]],"Q_rad2_per_s3":[[1e-10,0],[0,2e-10]]})";

std::string Model2(const std::string& r, const std::string& q) {
  return R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":["a","b"],"R_rad2_per_s":)" + r +
         R"(,"Q_rad2_per_s3":)" + q + "}";
}

// rows epochs of 2 gyros at 100 Hz; optional time step change after row `change_at` (to `dt2`).
std::string Csv(int rows, int change_at = -1, double dt2 = 0.01, const std::string& header = "t_s,a,b") {
  std::string s = header + "\n";
  unsigned x = 987654321u;
  double t = 0.0;
  for (int k = 0; k < rows; ++k) {
    x = x * 1103515245u + 12345u;
    char line[128];
    std::snprintf(line, sizeof line, "%.9f,%.6e,%.6e\n", t, ((x >> 8) % 1000) * 1e-6 - 5e-4,
                  ((x >> 4) % 777) * 1e-6 - 3.8e-4);
    s += line;
    t += (change_at >= 0 && k >= change_at) ? dt2 : 0.01;
  }
  return s;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

void Spit(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary);
  out << bytes;
}

struct Outcome {
  int rc = -1;        // exit status; -1 when killed by a signal
  int signal = 0;
  std::string err, out;
};

class Attack : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = (fs::path(VGYRO_TEST_TMP) / ("attack_" + std::string(info->name()))).string();
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    if (!HasFailure()) fs::remove_all(dir_);
  }
  std::string P(const std::string& name) const { return dir_ + "/" + name; }
  void Write(const std::string& name, const std::string& bytes) { Spit(P(name), bytes); }

  // `sh -c` in the scratch directory; VG is the vgyro executable. stdout/stderr captured unless the
  // command redirects them itself.
  Outcome Sh(const std::string& script, bool capture_stdout = true) {
    const std::string cmd = "cd '" + dir_ + "' && VG='" VGYRO_EXE "' && { " + script + " ; } " +
                            (capture_stdout ? ">stdout.txt " : "") + "2>stderr.txt";
    const int raw = std::system(("sh -c \"" + Escape(cmd) + "\"").c_str());
    Outcome r;
    if (WIFEXITED(raw)) {
      r.rc = WEXITSTATUS(raw);
    } else if (WIFSIGNALED(raw)) {
      r.signal = WTERMSIG(raw);
    }
    r.err = Slurp(P("stderr.txt"));
    r.out = capture_stdout ? Slurp(P("stdout.txt")) : "";
    return r;
  }
  static std::string Escape(const std::string& s) {
    std::string o;
    for (char c : s) {
      if (c == '"' || c == '\\' || c == '$' || c == '`') o += '\\';
      o += c;
    }
    return o;
  }
  // Asserts a clean exit with status `rc` and each of `has` on stderr.
  static void Expect(const Outcome& r, int rc, const std::vector<std::string>& has) {
    EXPECT_EQ(r.signal, 0) << "killed by signal " << r.signal << "\n" << r.err;
    EXPECT_LT(r.rc, 128) << r.err;
    EXPECT_EQ(r.rc, rc) << r.err;
    for (const auto& h : has) EXPECT_NE(r.err.find(h), std::string::npos) << "stderr lacks '" << h << "':\n" << r.err;
    EXPECT_EQ(r.err.find("terminate called"), std::string::npos) << r.err;
  }
  std::string dir_;
};

// ---------------------------------------------------------------- 1. integers and overflow
TEST_F(Attack, C1_TauWhoseDoubleOverflowsInt64) {
  Write("base.csv", Csv(2000));
  // 2 m overflows int64 for this m: refused as too large for the record, not a SIGSEGV.
  Expect(Sh("$VG allan base.csv -q --taus 6148914691236517206 -o x.csv"), 4, {"needs at least 2 clusters"});
  Expect(Sh("$VG allan base.csv -q --estimator nonoverlapping --taus 9223372036854775807 -o x.csv"), 4,
         {"needs at least 2 clusters"});
  EXPECT_FALSE(fs::exists(P("x.csv")));
}

TEST_F(Attack, C1_TauBeyondInt64IsAUsageError) {
  Write("base.csv", Csv(2000));
  Expect(Sh("$VG allan base.csv -q --taus 99999999999999999999999 -o x.csv"), 2, {"--taus"});
}

TEST_F(Attack, C1_NonFiniteFloatOptions) {
  Write("base.csv", Csv(2000));
  Write("m.json", kModel2);
  for (const char* v : {"nan", "inf", "-1", "1e999", "0x"}) {
    Expect(Sh(std::string("$VG fuse --skip-noise-check --match position base.csv --model m.json -o f.csv --sample-rate ") + v), 2, {"--sample-rate"});
    Expect(Sh(std::string("$VG fuse --skip-noise-check --match position base.csv --model m.json -o f.csv --fuser kalman --q-w ") + v), 2, {"--q-w"});
  }
}

TEST_F(Attack, C1_ChunkTimesGyrosBeyondTheMemoryLimit) {
  // 64 gyros x 2^24 epochs x 8 bytes = 8 GiB per chunk: refused before allocating.
  std::string r = "[", names = "[";
  for (int i = 0; i < 64; ++i) {
    r += std::string(i ? "," : "") + "[";
    for (int k = 0; k < 64; ++k) r += std::string(k ? "," : "") + (i == k ? "1e-6" : "0");
    r += "]";
    names += std::string(i ? "," : "") + "\"g" + std::to_string(i) + "\"";
  }
  r += "]";
  names += "]";
  Write("m64.json", R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"gyros":)" + names +
                        R"(,"R_rad2_per_s":)" + r + R"(,"Q_rad2_per_s3":)" + r + "}");
  Expect(Sh("$VG simulate --model m64.json --samples 100 --chunk 67108864 -q -o s.csv"), 2, {"--chunk", "1 GiB"});
}

// ---------------------------------------------------------------- 2. exceptions and allocations
TEST_F(Attack, C2_InvalidUtf8NameNeverReachesJsonDump) {
  Write("u.csv", Csv(3000, -1, 0.01, "t_s,a\xff,b"));
  Expect(Sh("$VG calibrate u.csv -q -o m.json"), 3, {"u.csv:1", "not valid UTF-8"});
  Write("s.bin", std::string(16 * 10, '\0'));
  Write("s.bin.json", "{\"sample_period_s\":0.01,\"gyros\":[\"a\\u00e9\",\"\xc3\x28\"]}");
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"s.bin.json", "UTF-8"});
}

TEST_F(Attack, C2_MillionColumns) {
  std::string h = "t_s";
  for (int i = 0; i < 100000; ++i) h += ",c" + std::to_string(i);  // < 1 MiB: the column limit hits first
  Write("wide.csv", h + "\n");
  Expect(Sh("$VG allan wide.csv -q -o x.csv"), 3, {"wide.csv:1", "max_columns"});
}

TEST_F(Attack, C2_LineThatNeverEnds) {
  Write("long.csv", "t_s,a\n0," + std::string(3 << 20, '1'));
  Expect(Sh("$VG allan long.csv -q -o x.csv"), 3, {"long.csv:2", "line longer than"});
}

TEST_F(Attack, C2_SidecarWithHundredThousandNames) {
  std::string n = "[";
  for (int i = 0; i < 100000; ++i) n += std::string(i ? "," : "") + "\"g" + std::to_string(i) + "\"";
  Write("s.bin", std::string(8, '\0'));
  Write("s.bin.json", "{\"sample_period_s\":0.01,\"gyros\":" + n + "]}");
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"s.bin.json", "max_columns"});
}

TEST_F(Attack, C2_ModelWithSixtyThousandRows) {
  std::string rows = "[";
  for (int i = 0; i < 60000; ++i) rows += std::string(i ? "," : "") + "[]";
  rows += "]";
  Write("m.json", Model2(rows, rows));
  Write("base.csv", Csv(500));
  Expect(Sh("$VG fuse --skip-noise-check --match position base.csv --model m.json -o f.csv"), 3, {"m.json", "max_gyros"});
}

TEST_F(Attack, C2_RecordLargerThanTheMemoryLimit) {
#if defined(__SANITIZE_ADDRESS__)
  GTEST_SKIP() << "ulimit -v and AddressSanitizer's shadow memory do not mix";
#else
  // A gzip bomb of 16 M short rows (256 MB of samples in memory) under a 200 MB address-space limit:
  // a clear error, not std::bad_alloc.
  const Outcome r = Sh("yes 0.25,0.5 | head -n 16000000 | gzip -1 > bomb.csv.gz && ulimit -v 200000 && "
                   "$VG allan bomb.csv.gz -q --sample-rate 100 -o x.csv");
  Expect(r, 4, {"bomb.csv.gz", "needs at least", "MiB of memory"});
  EXPECT_FALSE(fs::exists(P("x.csv")));
#endif
}

// ---------------------------------------------------------------- 3. data loss
TEST_F(Attack, C3_OutputOnTheInputIsRefused) {
  const std::string csv = Csv(500);
  Write("s.csv", csv);
  Write("m.json", kModel2);
  fs::create_directories(P("sub"));
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -o s.csv"), 2, {"same file"});
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -o ./sub/../s.csv"), 2, {"same file"});
  Expect(Sh("ln s.csv hard.csv && $VG fuse --skip-noise-check --match position s.csv --model m.json -o hard.csv"), 2, {"same file"});
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -o m.json"), 2, {"same file"});
  Expect(Sh("$VG allan s.csv -q -o s.csv"), 2, {"same file"});
  EXPECT_EQ(Slurp(P("s.csv")), csv);
}

TEST_F(Attack, C3_TwoOutputsOnOnePath) {
  Write("s.csv", Csv(500));
  Expect(Sh("$VG calibrate s.csv -q -o X --kalibr X"), 2, {"-o", "--kalibr", "same file"});
  Expect(Sh("$VG calibrate s.csv -q -o X --kalibr ./X"), 2, {"same file"});
  EXPECT_FALSE(fs::exists(P("X")));
}

TEST_F(Attack, C3_WriteErrorsAreNotExitZero) {
  Write("s.csv", Csv(500));
  Write("m.json", kModel2);
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -o - >/dev/full", false), 3, {"<stdout>", "write failed"});
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -o - >&-", false), 3, {"write failed"});
  Expect(Sh("$VG allan s.csv -q -o - >/dev/full", false), 3, {"write failed"});
  Expect(Sh("$VG simulate --model m.json --samples 100 -q -o - >/dev/full", false), 3, {"write failed"});
  Write("big.csv", Csv(20000));  // 1.5 MB of output: more than a pipe holds after `head` has gone
  // vgyro's own status through the pipe (sh has no pipefail).
  Expect(Sh("{ $VG fuse --skip-noise-check --match position big.csv --model m.json -o -; echo $? >rc.txt; } | head -c 10 >/dev/null; exit $(cat rc.txt)",
            false),
         3, {"write failed"});
}

TEST_F(Attack, C3_FileSizeLimitKeepsThePreviousOutput) {
  Write("s.csv", Csv(2000));
  Write("m.json", kModel2);
  Write("f.csv", "previous good output\n");
  // 20 blocks of 512 bytes (10 kB) is less than the ~150 kB output: the write fails with EFBIG.
  Expect(Sh("ulimit -f 20 && $VG fuse --skip-noise-check --match position s.csv --model m.json -o f.csv"), 3, {"f.csv", "write failed"});
  EXPECT_EQ(Slurp(P("f.csv")), "previous good output\n");
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find("vgyro-tmp"), std::string::npos) << "left behind: " << e.path();
  }
}

TEST_F(Attack, C3_InterruptedStreamingLeavesNoTornFile) {
  Write("s.csv", Csv(3000));
  Write("m.json", kModel2);
  Write("f.csv", "previous good output\n");
  // The input (a FIFO) stays open for 5 s after the data; the signal arrives after 2 s (slow sanitizer
  // builds included: the handler is installed before the input is opened).
  const Outcome r = Sh("mkfifo in1 && { $VG fuse --skip-noise-check --match position in1 --model m.json --chunk 1000 -o f.csv & pid=$!; "
                       "(cat s.csv; sleep 5) >in1 & sleep 2; kill -TERM $pid; wait $pid; }");
  Expect(r, 1, {"interrupted by signal 15", "not written"});
  EXPECT_TRUE(Slurp(P("f.csv")) == "previous good output\n") << "f.csv was replaced";
  for (const auto& e : fs::directory_iterator(dir_)) {
    EXPECT_EQ(e.path().filename().string().find("vgyro-tmp"), std::string::npos) << "left behind: " << e.path();
  }
  // On stdout the rows written so far stay, and the last one is complete.
  const Outcome s = Sh("mkfifo in2 && { $VG fuse --skip-noise-check --match position in2 --model m.json --chunk 1000 -o - >o.csv & pid=$!; "
                       "(cat s.csv; sleep 5) >in2 & sleep 2; kill -INT $pid; wait $pid; }",
                       false);
  Expect(s, 1, {"interrupted by signal 2", "last complete row"});
  const std::string o = Slurp(P("o.csv"));
  ASSERT_FALSE(o.empty());
  EXPECT_EQ(o.back(), '\n');
}

TEST_F(Attack, C3_GzipMembersAndTrailingGarbage) {
  const std::string a = Csv(1500), b = Csv(3000).substr(Csv(3000).find('\n') + 1);
  Write("a.csv", a);
  // Rows 1500..2999 of the same clock: the second member continues the first.
  std::string tail;
  {
    std::istringstream in(b);
    std::string line;
    int k = 0;
    while (std::getline(in, line)) {
      if (k++ >= 1500) tail += line + "\n";
    }
  }
  Write("b.csv", tail);
  const Outcome two = Sh("gzip -c a.csv > two.csv.gz && gzip -c b.csv >> two.csv.gz && $VG allan two.csv.gz -o x.csv");
  Expect(two, 0, {"3000 epochs (gzip)"});
  Expect(Sh("gzip -c a.csv > g1.csv.gz && printf 'garbage' >> g1.csv.gz && $VG allan g1.csv.gz -q -o x.csv"), 3,
         {"g1.csv.gz", "trailing data"});
  Expect(Sh("gzip -c a.csv > g2.csv.gz && cat b.csv >> g2.csv.gz && $VG allan g2.csv.gz -q -o x.csv"), 3,
         {"trailing data"});
}

// ---------------------------------------------------------------- 4. inputs wrongly accepted
TEST_F(Attack, C4_SidecarEpochsAndDtypeAgainstTheData) {
  std::string data(2 * 8 * 600, '\0');  // 600 epochs of 2 gyros
  Write("s.bin", data);
  Write("s.bin.json", R"({"sample_period_s":0.01,"gyros":["a"],"epochs":600})");  // 1 gyro: 1200 epochs
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"s.bin", "sidecar", "600"});
  Write("s.bin.json", R"({"sample_period_s":0.01,"gyros":["a","b"],"epochs":600,"dtype":"float32"})");
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"dtype"});
  // A stale sidecar next to a CSV file: the text is not read as float64.
  Write("x.csv", Csv(500));
  Write("x.csv.json", R"({"format":"vgyro-record","sample_period_s":0.01,"gyros":["a","b"],"epochs":500})");
  Expect(Sh("$VG allan x.csv -q -o y.csv"), 3, {"x.csv", "sidecar"});
}

TEST_F(Attack, C4_SidecarNamesValidatedLikeHeaderNames) {
  Write("s.bin", std::string(16 * 600, '\0'));
  Write("s.bin.json", R"({"sample_period_s":0.01,"gyros":["a,b","c"]})");
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"s.bin.json", "comma"});
  Write("s.bin.json", R"({"sample_period_s":0.01,"gyros":["t_s","c"]})");
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"reserved"});
}

TEST_F(Attack, C4_ByteOrderMarkIsStripped) {
  Write("bom.csv", "\xEF\xBB\xBF" + Csv(2000));
  const Outcome r = Sh("$VG allan bom.csv -q -o -");
  Expect(r, 0, {});
  EXPECT_EQ(r.out.rfind("m,tau_s,count,adev_a,", 0), 0u) << r.out.substr(0, 80);
}

TEST_F(Attack, C4_ModelsWithNegativeVariancesOrNonPsdR) {
  Write("s.csv", Csv(500));
  Write("neg.json", Model2("[[-1e-6,0],[0,2e-6]]", "[[1e-10,0],[0,2e-10]]"));
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model neg.json -o f.csv"), 3, {"neg.json", "negative variance"});
  Write("negq.json", Model2("[[1e-6,0],[0,2e-6]]", "[[1e-10,0],[0,-2e-10]]"));
  Expect(Sh("$VG compare s.csv --model negq.json -q --json c.json"), 3, {"negq.json", "negative variance"});
  Write("npsd.json", Model2("[[1e-6,3e-6],[3e-6,2e-6]]", "[[1e-10,0],[0,2e-10]]"));
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model npsd.json -o f.csv"), 3, {"npsd.json", "not positive semidefinite"});
  EXPECT_FALSE(fs::exists(P("f.csv")));
}

TEST_F(Attack, C4_DuplicateJsonKeys) {
  Write("s.csv", Csv(500));
  Write("m.json", R"({"format":"vgyro-model","version":1,"sample_period_s":0.01,"sample_period_s":1,)"
                  R"("R_rad2_per_s":[[1e-6,0],[0,2e-6]],"Q_rad2_per_s3":[[1e-10,0],[0,2e-10]]})");
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -o f.csv"), 3, {"m.json", "sample_period_s", "twice"});
  Write("s.bin", std::string(16 * 600, '\0'));
  Write("s.bin.json", R"({"sample_period_s":0.01,"gyros":["a","b"],"gyros":["c","d"]})");
  Expect(Sh("$VG allan s.bin -q -o x.csv"), 3, {"s.bin.json", "gyros", "twice"});
}

TEST_F(Attack, C4_LaterRateChangeAndGapsAreReportedEvenWithQuiet) {
  // 3000 rows at 100 Hz, then 3000 at 105.3 Hz (step 0.0095 s: no gap, 5 % off).
  Write("rc.csv", Csv(6000, 3000, 0.0095));
  Expect(Sh("$VG allan rc.csv -q -o x.csv"), 0, {"SAMPLE RATE CHANGES"});
  // One gap (half a second missing) with -q.
  std::string gap_csv = "t_s,a,b\n";
  for (int k = 0; k < 3000; ++k) {
    if (k >= 1500 && k < 1550) continue;  // 0.5 s missing
    char line[96];
    std::snprintf(line, sizeof line, "%.2f,%.6e,%.6e\n", k * 0.01, 1e-4 * (k % 7), 1e-4 * (k % 5));
    gap_csv += line;
  }
  Write("gap.csv", gap_csv);
  Expect(Sh("$VG allan gap.csv -q -o x.csv"), 0, {"1 gap"});
  Write("m.json", kModel2);
  Expect(Sh("$VG fuse --skip-noise-check --match position gap.csv --model m.json -q -o f.csv"), 0, {"1 gap"});
  // calibrate may refuse so short a record (exit 4), but it says so and shows the gap first.
  const Outcome c = Sh("$VG calibrate gap.csv -q -o cal.json");
  EXPECT_EQ(c.signal, 0);
  EXPECT_NE(c.err.find("1 gap"), std::string::npos) << c.err;
}

// Issue 15 item 7: `-o x.bin` really writes binary (4 float64 per epoch and a sidecar), readable back.
TEST_F(Attack, FuseBinaryOutputIsABinaryRecord) {
  Write("s.csv", Csv(3000));
  Write("m.json", kModel2);
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -q -o f.bin"), 0, {});
  EXPECT_EQ(fs::file_size(P("f.bin")), 3000u * 4 * 8);
  EXPECT_NE(Slurp(P("f.bin.json")).find("\"epochs\": 3000"), std::string::npos) << Slurp(P("f.bin.json"));
  // The same numbers as the CSV output (17 significant digits round-trip exactly).
  Expect(Sh("$VG fuse --skip-noise-check --match position s.csv --model m.json -q -o f.csv"), 0, {});
  const std::string csv = Slurp(P("f.csv"));
  const std::string bin = Slurp(P("f.bin"));
  std::istringstream in(csv);
  std::string line;
  std::getline(in, line);  // header
  for (int k = 0; k < 3000 && std::getline(in, line); k += 1) {
    double t, rate, var;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf", &t, &rate, &var), 3);
    double b[2];
    std::memcpy(b, bin.data() + static_cast<size_t>(k) * 32, 16);
    ASSERT_EQ(b[0], rate) << "epoch " << k;
    ASSERT_EQ(b[1], var) << "epoch " << k;
  }
  Expect(Sh("$VG allan f.bin -q --columns rate_rad_s -o a.csv"), 0, {});
}

TEST_F(Attack, C4_UnknownSubcommandIsAUsageError) {
  Expect(Sh("$VG NOSUCHCOMMAND --help"), 2, {"unknown subcommand 'NOSUCHCOMMAND'"});
  Expect(Sh("$VG NOSUCHCOMMAND"), 2, {"unknown subcommand"});
  Expect(Sh("$VG --help"), 0, {});
}

}  // namespace
