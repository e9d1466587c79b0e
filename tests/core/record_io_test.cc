// Record I/O: round trips (CSV, binary, gzip, streaming chunk sizes) and every bad-input case,
// each checked for its status code and for what the message names (file, line, column).
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <random>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "test_util.h"
#include "vgyro/core/record_io.h"

namespace vgyro {
namespace {

using ::testing::HasSubstr;

std::string TempPath(const std::string& name) {
  return ::testing::TempDir() + "vgyro_rio_" + std::to_string(::getpid()) + "_" + name;
}

std::string WriteText(const std::string& name, const std::string& text) {
  const std::string p = TempPath(name);
  std::ofstream f(p, std::ios::binary);
  f << text;
  return p;
}

std::string WriteGz(const std::string& name, const std::string& text) {
  const std::string p = TempPath(name);
  gzFile f = gzopen(p.c_str(), "wb");
  gzwrite(f, text.data(), static_cast<unsigned>(text.size()));
  gzclose(f);
  return p;
}

std::string ReadBytes(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

GyroRecord RandomRecord(int g, Eigen::Index n, double T, unsigned seed) {
  std::mt19937_64 gen(seed);
  std::normal_distribution<double> nd(0.0, 1e-3);
  GyroRecord r;
  r.sample_period_s = T;
  r.samples.resize(g, n);
  for (Eigen::Index k = 0; k < n; ++k) {
    for (int i = 0; i < g; ++i) r.samples(i, k) = nd(gen) * std::pow(10.0, i % 5 - 2);
  }
  for (int i = 0; i < g; ++i) r.gyro_names.push_back("gyro" + std::to_string(i));
  return r;
}

// Expects `s` to fail with `code` and a message containing every piece of `parts`.
void ExpectError(const Status& s, StatusCode code, const std::vector<std::string>& parts) {
  ASSERT_FALSE(s.ok());
  EXPECT_EQ(s.code(), code) << s.ToString();
  for (const auto& p : parts) EXPECT_NE(s.message().find(p), std::string::npos) << "'" << p << "' not in: " << s.message();
}

template <typename T>
void ExpectError(const StatusOr<T>& s, StatusCode code, const std::vector<std::string>& parts) {
  ExpectError(s.status(), code, parts);
}

// ----------------------------------------------------------------------------------------------
// Round trips.

TEST(RecordIo, CsvRoundTripIsExact) {
  const GyroRecord rec = RandomRecord(3, 3000, 0.01, 1);
  const std::string p = TempPath("rt.csv");
  ASSERT_TRUE(WriteRecord(rec, p, {}).ok());
  TimingReport tr;
  auto back = ReadRecord(p, {}, &tr);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->gyro_names, rec.gyro_names);
  EXPECT_EQ(back->samples, rec.samples);  // shortest round-trip formatting is exact
  EXPECT_NEAR(back->sample_period_s, 0.01, 1e-14);
  ASSERT_EQ(back->time_s.size(), 3000);
  EXPECT_DOUBLE_EQ(back->time_s(2999), 29.99);
  EXPECT_TRUE(tr.has_time_column);
  EXPECT_EQ(tr.epochs, 3000);
  EXPECT_EQ(tr.gaps, 0);
  EXPECT_LT(tr.jitter_rms_s, 1e-14);
  EXPECT_FALSE(tr.compressed);
  EXPECT_EQ(ReadBytes(p).substr(0, 24), "t_s,gyro0,gyro1,gyro2\n0,");
}

TEST(RecordIo, CsvLowerPrecisionRoundsToThatManyDigits) {
  GyroRecord rec = RandomRecord(2, 10, 1.0, 2);
  const std::string p = TempPath("prec.csv");
  WriteOptions w;
  w.precision = 6;
  ASSERT_TRUE(WriteRecord(rec, p, w).ok());
  auto back = ReadRecord(p, {});
  ASSERT_TRUE(back.ok());
  EXPECT_EIGEN_NEAR(back->samples, rec.samples, 5e-6, 0.0);
  EXPECT_NE(back->samples, rec.samples);
}

TEST(RecordIo, BinaryRoundTripWithSidecar) {
  const GyroRecord rec = RandomRecord(6, 5000, 0.005, 3);
  const std::string p = TempPath("rt.bin");
  ASSERT_TRUE(WriteRecord(rec, p, {}).ok());
  EXPECT_EQ(ReadBytes(p).size(), size_t{6 * 5000 * 8});
  const std::string sidecar = ReadBytes(p + ".json");
  EXPECT_THAT(sidecar, HasSubstr("\"sample_period_s\": 0.005"));
  EXPECT_THAT(sidecar, HasSubstr("\"gyros\""));
  TimingReport tr;
  auto back = ReadRecord(p, {}, &tr);
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->samples, rec.samples);
  EXPECT_EQ(back->gyro_names, rec.gyro_names);
  EXPECT_EQ(back->sample_period_s, 0.005);
  EXPECT_EQ(back->time_s.size(), 0);
  EXPECT_FALSE(tr.has_time_column);
  EXPECT_EQ(tr.epochs, 5000);
  // The bytes are little-endian float64, epoch-major: the second double is gyro 1 of epoch 0.
  const std::string bytes = ReadBytes(p);
  double v;
  std::memcpy(&v, bytes.data() + 8, 8);
  EXPECT_EQ(v, rec.samples(1, 0));
}

// The binary writer's two paths give the same bytes: a contiguous chunk is written as it is in memory
// (large ones straight to the file, past the output buffer), a strided one (a block of a taller matrix) is
// converted epoch by epoch. Small, large (> 1 MiB) and strided appends interleaved keep their order.
TEST(RecordIo, BinaryWriterContiguousAndStridedChunksInOrder) {
  const GyroRecord rec = RandomRecord(3, 70000, 0.01, 9);  // 70000 x 3 x 8 = 1.68 MB: above the 1 MiB buffer
  Eigen::MatrixXd tall = Eigen::MatrixXd::Zero(5, rec.samples.cols());
  tall.middleRows(1, 3) = rec.samples;  // outer stride 5 != 3 gyros: the converting path
  const std::string p = TempPath("paths.bin");
  auto w = RecordWriter::Open(p, rec.gyro_names, rec.sample_period_s, {});
  ASSERT_TRUE(w.ok()) << w.status().ToString();
  ASSERT_TRUE((*w)->Append(rec.samples.leftCols(10)).ok());                      // small, buffered
  ASSERT_TRUE((*w)->Append(tall.middleRows(1, 3).middleCols(10, 20)).ok());      // strided
  ASSERT_TRUE((*w)->Append(rec.samples.middleCols(30, 60000)).ok());             // 1.44 MB, direct
  ASSERT_TRUE((*w)->Append(tall.middleRows(1, 3).rightCols(9970)).ok());        // strided tail
  ASSERT_TRUE((*w)->Append(rec.samples.leftCols(0)).ok());                       // nothing
  EXPECT_EQ((*w)->epochs_written(), 70000);
  ASSERT_TRUE((*w)->Close().ok());
  EXPECT_EQ(ReadBytes(p).size(), size_t{3 * 70000 * 8});
  auto back = ReadRecord(p, {});
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->samples, rec.samples);
  EXPECT_THAT(ReadBytes(p + ".json"), HasSubstr("\"epochs\": 70000"));
}

TEST(RecordIo, GzipRoundTripsCsvAndBinary) {
  const GyroRecord rec = RandomRecord(4, 2500, 0.1, 4);
  for (const std::string name : {"rt.csv.gz", "rt.bin.gz"}) {
    const std::string p = TempPath(name);
    ASSERT_TRUE(WriteRecord(rec, p, {}).ok()) << name;
    const std::string bytes = ReadBytes(p);
    ASSERT_GE(bytes.size(), 2u);
    EXPECT_EQ(static_cast<unsigned char>(bytes[0]), 0x1f) << name;  // gzip magic
    EXPECT_EQ(static_cast<unsigned char>(bytes[1]), 0x8b) << name;
    TimingReport tr;
    auto back = ReadRecord(p, {}, &tr);
    ASSERT_TRUE(back.ok()) << name << ": " << back.status().ToString();
    EXPECT_EQ(back->samples, rec.samples) << name;
    EXPECT_TRUE(tr.compressed) << name;
  }
  // Detection is by content, not by name: gzip data under a plain name reads too.
  const std::string odd = WriteGz("gz_no_suffix.csv", "t_s,a\n0,1\n1,2\n2,3\n");
  auto r = ReadRecord(odd, {});
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->samples(0, 2), 3.0);
}

TEST(RecordIo, StreamingGivesTheSameDataForAnyChunkSize) {
  const GyroRecord rec = RandomRecord(3, 4000, 0.01, 5);
  for (const std::string name : {"stream.csv", "stream.bin"}) {
    const std::string p = TempPath(name);
    ASSERT_TRUE(WriteRecord(rec, p, {}).ok());
    for (Eigen::Index chunk_size : {1, 7, 1000, 1025, 1026, 100000}) {
      auto reader = RecordReader::Open(p, {});
      ASSERT_TRUE(reader.ok()) << reader.status().ToString();
      Eigen::MatrixXd all(3, 0), chunk;
      Eigen::VectorXd t;
      while (true) {
        auto n = (*reader)->Next(&chunk, chunk_size, &t);
        ASSERT_TRUE(n.ok()) << n.status().ToString();
        if (*n == 0) break;
        ASSERT_LE(*n, chunk_size);
        all.conservativeResize(3, all.cols() + *n);
        all.rightCols(*n) = chunk.leftCols(*n);
      }
      EXPECT_EQ(all, rec.samples) << name << " chunk " << chunk_size;
      EXPECT_EQ((*reader)->timing().epochs, 4000);
    }
  }
}

TEST(RecordIo, StreamingWriterTimesContinueAcrossChunks) {
  const std::string p = TempPath("wstream.csv");
  auto w = RecordWriter::Open(p, {"a"}, 0.5, {});
  ASSERT_TRUE(w.ok());
  ASSERT_TRUE((*w)->Append(Eigen::MatrixXd::Constant(1, 2, 1.0)).ok());
  ASSERT_TRUE((*w)->Append(Eigen::MatrixXd::Constant(1, 1, 2.0)).ok());
  EXPECT_EQ((*w)->epochs_written(), 3);
  ASSERT_TRUE((*w)->Close().ok());
  EXPECT_EQ(ReadBytes(p), "t_s,a\n0,1\n0.5,1\n1,2\n");
}

// AppendWithTimes: the given times go to the t_s column (CSV) exactly as given, across chunks and mixed
// with Append (which continues at k T from the first epoch); a size mismatch is refused; the binary
// writer keeps only the samples (its times are k T by the sidecar's period).
TEST(RecordIo, AppendWithTimesWritesTheGivenTimes) {
  const std::string p = TempPath("wtimes.csv");
  auto w = RecordWriter::Open(p, {"a", "b"}, 0.5, {});
  ASSERT_TRUE(w.ok());
  Eigen::MatrixXd c(2, 2);
  c << 1, 2, 3, 4;
  ASSERT_TRUE((*w)->AppendWithTimes(c, Eigen::Vector2d(10.0, 10.25)).ok());
  EXPECT_EQ((*w)->epochs_written(), 2);
  const Status bad = (*w)->AppendWithTimes(c, Eigen::VectorXd::Constant(3, 11.0));
  EXPECT_EQ(bad.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("2 epochs but 3 times"), std::string::npos) << bad.message();
  EXPECT_EQ((*w)->epochs_written(), 2);
  EXPECT_EQ((*w)->AppendWithTimes(Eigen::MatrixXd::Zero(3, 1), Eigen::VectorXd::Zero(1)).code(),
            StatusCode::kInvalidArgument);
  ASSERT_TRUE((*w)->AppendWithTimes(Eigen::MatrixXd::Constant(2, 1, 0.125), Eigen::VectorXd::Constant(1, 1e-3)).ok());
  ASSERT_TRUE((*w)->Append(Eigen::MatrixXd::Constant(2, 1, -1.0)).ok());
  EXPECT_EQ((*w)->epochs_written(), 4);
  ASSERT_TRUE((*w)->Close().ok());
  EXPECT_EQ(ReadBytes(p), "t_s,a,b\n10,1,3\n10.25,2,4\n0.001,0.125,0.125\n1.5,-1,-1\n");

  WriteOptions no_t;
  no_t.time_column = false;
  const std::string q = TempPath("wtimes_not.csv");
  auto w2 = RecordWriter::Open(q, {"a"}, 1.0, no_t);
  ASSERT_TRUE(w2.ok());
  ASSERT_TRUE((*w2)->AppendWithTimes(Eigen::MatrixXd::Constant(1, 2, 7.0), Eigen::Vector2d(3.0, 4.0)).ok());
  ASSERT_TRUE((*w2)->Close().ok());
  EXPECT_EQ(ReadBytes(q), "a\n7\n7\n");

  const std::string b = TempPath("wtimes.bin");
  auto wb = RecordWriter::Open(b, {"a", "b"}, 0.5, {});
  ASSERT_TRUE(wb.ok());
  ASSERT_TRUE((*wb)->AppendWithTimes(c, Eigen::Vector2d(10.0, 10.25)).ok());
  EXPECT_EQ((*wb)->epochs_written(), 2);
  ASSERT_TRUE((*wb)->Close().ok());
  auto rec = ReadRecord(b, {});
  ASSERT_TRUE(rec.ok()) << rec.status().ToString();
  EXPECT_EQ(rec->samples, c);
  EXPECT_EQ(rec->sample_period_s, 0.5);
}

// ----------------------------------------------------------------------------------------------
// CSV features.

TEST(RecordIo, HeaderlessCsvNeedsTheSampleRate) {
  const std::string p = WriteText("nohdr.csv", "1,2,3\n4,5,6\n");
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument, {p, "no header", "ReadOptions::sample_rate_hz"});
  ReadOptions o;
  o.sample_rate_hz = 4.0;
  TimingReport tr;
  auto r = ReadRecord(p, o, &tr);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->gyro_names, (std::vector<std::string>{"g0", "g1", "g2"}));
  EXPECT_EQ(r->sample_period_s, 0.25);
  EXPECT_EQ(r->samples(2, 1), 6.0);
  EXPECT_FALSE(tr.has_time_column);
  EXPECT_THAT(tr.Summary(), HasSubstr("no time column"));
}

TEST(RecordIo, HeaderWithoutTimeColumnNeedsTheSampleRate) {
  const std::string p = WriteText("notime.csv", "a,b\n1,2\n");
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument, {p, "no time column", "ReadOptions::sample_rate_hz"});
}

TEST(RecordIo, CommentsBlankLinesCrlfAndSpaces) {
  const std::string p = WriteText("misc.csv",
                                  "# produced by a test\r\n"
                                  "t_s, x , y\r\n"
                                  "# mid comment\r\n"
                                  "0, 1.5, +2\r\n"
                                  "\r\n"
                                  "0.5,-1e-3,  4 \r\n"
                                  "1.0,3,5");  // no final newline
  TimingReport tr;
  auto r = ReadRecord(p, {}, &tr);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->gyro_names, (std::vector<std::string>{"x", "y"}));
  Eigen::MatrixXd want(2, 3);
  want << 1.5, -1e-3, 3, 2, 4, 5;
  EXPECT_EQ(r->samples, want);
  EXPECT_EQ(r->sample_period_s, 0.5);
  EXPECT_EQ(tr.comment_lines, 2);
}

TEST(RecordIo, ColumnSelectionKeepsTheGivenOrder) {
  const std::string p = WriteText("sel.csv", "a,t_s,b,c\n1,0,2,3\n4,1,5,6\n");
  ReadOptions o;
  o.columns = {"c", "a"};
  auto r = ReadRecord(p, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->gyro_names, (std::vector<std::string>{"c", "a"}));
  Eigen::MatrixXd want(2, 2);
  want << 3, 6, 1, 4;
  EXPECT_EQ(r->samples, want);
  o.columns = {"a", "zz"};
  ExpectError(ReadRecord(p, o), StatusCode::kNotFound, {p, "'zz'", "a, b, c"});
  o.columns = {"t_s"};
  ExpectError(ReadRecord(p, o), StatusCode::kInvalidArgument, {"time column"});
  o.columns = {"a", "a"};
  ExpectError(ReadRecord(p, o), StatusCode::kInvalidArgument, {"'a' given twice"});
  // An unselected column is not parsed, but the column count still is.
  const std::string q = WriteText("sel2.csv", "t_s,a,junk\n0,1,x\n1,2,y\n");
  o.columns = {"a"};
  auto r2 = ReadRecord(q, o);
  ASSERT_TRUE(r2.ok()) << r2.status().ToString();
  EXPECT_EQ(r2->samples(0, 1), 2.0);
}

TEST(RecordIo, ColumnSelectionInBinary) {
  const GyroRecord rec = RandomRecord(4, 100, 1.0, 6);
  const std::string p = TempPath("selb.bin");
  ASSERT_TRUE(WriteRecord(rec, p, {}).ok());
  ReadOptions o;
  o.columns = {"gyro3", "gyro1"};
  auto r = ReadRecord(p, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->samples.row(0), rec.samples.row(3));
  EXPECT_EQ(r->samples.row(1), rec.samples.row(1));
  o.columns = {"nope"};
  ExpectError(ReadRecord(p, o), StatusCode::kNotFound, {"'nope'", "gyro0"});
}

TEST(RecordIo, RateUnitsAreScaledToRadPerS) {
  const std::string p = WriteText("units.csv", "t_s,a\n0,180\n1,3600\n");
  ReadOptions o;
  o.rate_unit = RateUnit::kDegPerS;
  auto r = ReadRecord(p, o);
  ASSERT_TRUE(r.ok());
  EXPECT_DOUBLE_EQ(r->samples(0, 0), kPi);
  o.rate_unit = RateUnit::kDegPerH;
  r = ReadRecord(p, o);
  ASSERT_TRUE(r.ok());
  EXPECT_DOUBLE_EQ(r->samples(0, 1), kPi / 180.0);  // 3600 deg/h = 1 deg/s
  // The same scale for binary data.
  GyroRecord rec = RandomRecord(1, 3, 1.0, 7);
  const std::string b = TempPath("units.bin");
  ASSERT_TRUE(WriteRecord(rec, b, {}).ok());
  o.rate_unit = RateUnit::kDegPerS;
  r = ReadRecord(b, o);
  ASSERT_TRUE(r.ok());
  EXPECT_DOUBLE_EQ(r->samples(0, 2), rec.samples(0, 2) * kDegToRad);
}

TEST(RecordIo, AngleInputIsKeptAsAngle) {
  const std::string p = WriteText("angle.csv", "t_s,a\n0,0\n0.5,1\n1,3\n");
  ReadOptions o;
  o.input = InputKind::kAngle;
  auto r = ReadRecord(p, o);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->kind, InputKind::kAngle);
  EXPECT_EQ(r->samples(0, 2), 3.0);  // not differenced by the reader
  const GyroRecord rate = r->AsRate();
  EXPECT_EQ(rate.samples(0, 1), 4.0);  // (3 - 1) / 0.5
}

TEST(RecordIo, TimestampNanosecondsAreExact) {
  // Absolute epoch times near 1.7e18 ns: doubles cannot hold them exactly, integer steps can.
  std::string text = "timestamp_ns,a\n";
  const std::int64_t t0 = 1700000000123456789LL;
  for (int k = 0; k < 50; ++k) text += std::to_string(t0 + k * 10000000LL) + "," + std::to_string(k) + "\n";
  const std::string p = WriteText("ns.csv", text);
  TimingReport tr;
  auto r = ReadRecord(p, {}, &tr);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->sample_period_s, 0.01);
  EXPECT_EQ(tr.jitter_rms_s, 0.0);
  EXPECT_EQ(tr.min_dt_s, 0.01);
  EXPECT_EQ(tr.max_dt_s, 0.01);
  EXPECT_NEAR(r->time_s(0), 1.700000000123456789e9, 1e-6);
}

TEST(RecordIo, GapsAndJitterAreReported) {
  // Steps alternate 0.00995 / 0.01005 s around T = 0.01 s (jitter 5e-5 s rms), and one step of
  // 0.05 s ends at row 30, which is on line 32 (header at line 1, row 0 at line 2).
  std::string text = "t_s,a\n";
  double t = 0.0;
  for (int k = 0; k < 60; ++k) {
    if (k > 0) t += (k == 30) ? 0.05 : (k % 2 ? 0.00995 : 0.01005);
    char buf[64];
    std::snprintf(buf, sizeof(buf), "%.6f,1\n", t);
    text += buf;
  }
  const std::string p = WriteText("gaps.csv", text);
  ReadOptions o;
  o.sample_rate_hz = 100.0;  // T = 0.01; the median step 0.00995 is within the 1 % allowed
  TimingReport tr;
  auto r = ReadRecord(p, o, &tr);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(tr.gaps, 1);
  EXPECT_EQ(tr.first_gap_line, 32);
  EXPECT_NEAR(tr.largest_gap_s, 0.05, 1e-9);
  EXPECT_NEAR(tr.jitter_rms_s, 5e-5, 1e-9);
  EXPECT_NEAR(tr.min_dt_s, 0.00995, 1e-9);
  EXPECT_NEAR(tr.max_dt_s, 0.05, 1e-9);
  EXPECT_THAT(tr.Summary(), HasSubstr("1 gap (largest 0.05 s, first at line 32)"));
  // The gap does not remove or add epochs: the caller decides what to do.
  EXPECT_EQ(r->num_epochs(), 60);
}

TEST(RecordIo, GapsAfterTheReadAheadRowsAreCountedToo) {
  std::string text = "t_s,a\n";
  for (int k = 0; k < 3000; ++k) text += std::to_string(k < 2500 ? k : k + 3) + ",0\n";
  const std::string p = WriteText("gaps2.csv", text);
  TimingReport tr;
  auto r = ReadRecord(p, {}, &tr);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->sample_period_s, 1.0);
  EXPECT_EQ(tr.gaps, 1);
  EXPECT_EQ(tr.first_gap_line, 2502);  // row k = 2500 is on line 2502
  EXPECT_EQ(tr.largest_gap_s, 4.0);
}

TEST(RecordIo, SampleRateOptionIsCheckedAgainstTheTimeColumn) {
  const std::string p = WriteText("rate.csv", "t_s,a\n0,1\n0.01,1\n0.02,1\n0.03,1\n");
  ReadOptions o;
  o.sample_rate_hz = 100.5;  // 0.5 %: accepted and reported
  TimingReport tr;
  auto r = ReadRecord(p, o, &tr);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->sample_period_s, 1.0 / 100.5);
  EXPECT_NEAR(tr.rate_mismatch_rel, 0.005, 1e-9);
  EXPECT_THAT(tr.Summary(), HasSubstr("differs from the time column"));
  o.sample_rate_hz = 50.0;
  ExpectError(ReadRecord(p, o), StatusCode::kInvalidArgument, {p, "ReadOptions::sample_rate_hz = 50 Hz", "median step 0.01 s"});
}

// ----------------------------------------------------------------------------------------------
// Bad input: CSV.

TEST(RecordIoErrors, HeaderNameWithAQuoteOrControlCharacter) {
  // Regression (libFuzzer, fuzz_csv_reader, 2026-12-16): a header cell holding NUL bytes and a quote
  // was accepted as a gyro name that the writer then refused, so a read record could not be written
  // back. Such names are now refused at the header, with the bad bytes escaped in the message.
  const std::string crash("\x94\0\0 `\0\0" "89047319\"\n0.61492195387645\n", 34);
  ReadOptions rate;
  rate.sample_rate_hz = 100.0;
  const std::string p = WriteText("ctrlname.csv", crash);
  ExpectError(ReadRecord(p, rate), StatusCode::kInvalidArgument,
              {p + ":1:", "column 1", "\\x00", "quote or a control character"});
  const std::string q = WriteText("quotename.csv", "t_s,a\"b\n0,1\n");
  ExpectError(ReadRecord(q, {}), StatusCode::kInvalidArgument, {q + ":1:", "column 2", "a\"b"});
  // A name wrapped in quotes is still fine.
  const std::string ok = WriteText("quoted.csv", "t_s,\"gx\"\n0,1\n0.01,2\n");
  auto r = ReadRecord(ok, {});
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->gyro_names, std::vector<std::string>{"gx"});
}

TEST(RecordIoErrors, MissingFile) {
  const std::string p = TempPath("does_not_exist.csv");
  ExpectError(ReadRecord(p, {}), StatusCode::kNotFound, {p});
  const std::string b = TempPath("does_not_exist.bin");
  ExpectError(ReadRecord(b, {}), StatusCode::kNotFound, {b});
}

TEST(RecordIoErrors, NonNumericCellNamesLineAndColumn) {
  const std::string p = WriteText("bad_cell.csv", "# c\nt_s,a,b\n0,1,2\n1,3,abc\n");
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument,
              {p + ":4: ", "column 3 ('b')", "'abc' is not a number"});
}

TEST(RecordIoErrors, BadFirstRowOfAHeaderlessFileIsAnErrorNotAHeader) {
  const std::string p = WriteText("bad_first.csv", "1,x2\n3,4\n");
  ReadOptions o;
  o.sample_rate_hz = 1;
  ExpectError(ReadRecord(p, o), StatusCode::kInvalidArgument, {p + ":1: ", "column 2 ('g1')", "'x2'"});
}

TEST(RecordIoErrors, EmptyCell) {
  const std::string p = WriteText("empty_cell.csv", "t_s,a,b\n0,1,2\n1,,2\n");
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument, {p + ":3: ", "column 2 ('a')", "empty cell"});
}

TEST(RecordIoErrors, WrongColumnCount) {
  const std::string few = WriteText("few.csv", "t_s,a,b\n0,1,2\n1,2\n");
  ExpectError(ReadRecord(few, {}), StatusCode::kInvalidArgument, {few + ":3: ", "expected 3 columns, found 2"});
  const std::string many = WriteText("many.csv", "t_s,a,b\n0,1,2\n1,2,3\n2,3,4,5\n");
  ExpectError(ReadRecord(many, {}), StatusCode::kInvalidArgument, {many + ":4: ", "expected 3 columns, found 4"});
}

TEST(RecordIoErrors, NonFiniteValues) {
  for (const std::string cell : {"nan", "NaN", "inf", "-inf", "1e999"}) {
    const std::string p = WriteText("nonfinite.csv", "t_s,a,b\n0,1,2\n1,2," + cell + "\n");
    ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument,
                {p + ":3: ", "column 3 ('b')", "non-finite value '" + cell + "'"});
  }
  const std::string t = WriteText("nonfinite_t.csv", "t_s,a\n0,1\nnan,2\n");
  ExpectError(ReadRecord(t, {}), StatusCode::kInvalidArgument, {t + ":3: ", "column 1 ('t_s')", "non-finite"});
}

TEST(RecordIoErrors, TimeMustIncrease) {
  const std::string dup = WriteText("dup.csv", "t_s,a\n0,1\n1,1\n1,1\n");
  ExpectError(ReadRecord(dup, {}), StatusCode::kInvalidArgument, {dup + ":4: ", "'t_s'", "duplicate time stamp"});
  const std::string back = WriteText("back.csv", "t_s,a\n0,1\n1,1\n2,1\n1.5,1\n");
  ExpectError(ReadRecord(back, {}), StatusCode::kInvalidArgument, {back + ":5: ", "time goes backwards"});
  const std::string ns = WriteText("dup_ns.csv", "timestamp_ns,a\n100,1\n200,1\n200,1\n");
  ExpectError(ReadRecord(ns, {}), StatusCode::kInvalidArgument, {ns + ":4: ", "'timestamp_ns'", "duplicate"});
}

TEST(RecordIoErrors, ErrorsAfterTheReadAheadRowsNameTheLine) {
  std::string text = "t_s,a\n";
  for (int k = 0; k < 3000; ++k) text += std::to_string(k) + "," + (k == 2000 ? "oops" : "1") + "\n";
  const std::string p = WriteText("late_bad.csv", text);
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument, {p + ":2002: ", "column 2 ('a')", "'oops'"});
  // The error is sticky for a streaming reader.
  auto reader = RecordReader::Open(p, {});
  ASSERT_TRUE(reader.ok());
  Eigen::MatrixXd chunk;
  auto n = (*reader)->Next(&chunk, 1500);
  ASSERT_TRUE(n.ok());
  EXPECT_EQ(*n, 1500);
  EXPECT_FALSE((*reader)->Next(&chunk, 1500).ok());
  EXPECT_FALSE((*reader)->Next(&chunk, 1500).ok());
}

TEST(RecordIoErrors, EmptyAndHeaderOnlyFiles) {
  const std::string empty = WriteText("empty.csv", "");
  ExpectError(ReadRecord(empty, {}), StatusCode::kOutOfRange, {empty, "empty file"});
  const std::string comments = WriteText("comments.csv", "# nothing\n\n# here\n");
  ExpectError(ReadRecord(comments, {}), StatusCode::kOutOfRange, {comments, "empty file"});
  const std::string hdr = WriteText("hdr.csv", "# c\nt_s,a\n");
  ExpectError(ReadRecord(hdr, {}), StatusCode::kOutOfRange, {hdr + ":2: ", "header only"});
  const std::string one = WriteText("one.csv", "t_s,a\n0,1\n");
  ExpectError(ReadRecord(one, {}), StatusCode::kOutOfRange, {one, "only one data row", "ReadOptions::sample_rate_hz"});
}

TEST(RecordIoErrors, HeaderProblems) {
  const std::string dup = WriteText("dupname.csv", "t_s,a,a\n0,1,2\n");
  ExpectError(ReadRecord(dup, {}), StatusCode::kInvalidArgument, {dup + ":1: ", "'a' appears twice"});
  const std::string two_t = WriteText("two_t.csv", "t_s,a,timestamp_ns\n0,1,2\n");
  ExpectError(ReadRecord(two_t, {}), StatusCode::kInvalidArgument, {two_t + ":1: ", "two time columns"});
  const std::string noname = WriteText("noname.csv", "t_s,,b\n0,1,2\n");
  ExpectError(ReadRecord(noname, {}), StatusCode::kInvalidArgument, {noname + ":1: ", "column 2 has no name"});
  const std::string only_t = WriteText("only_t.csv", "t_s\n0\n1\n");
  ExpectError(ReadRecord(only_t, {}), StatusCode::kInvalidArgument, {only_t, "no gyro columns"});
}

TEST(RecordIoErrors, TruncatedGzip) {
  std::string text = "t_s,a\n";
  for (int k = 0; k < 20000; ++k) text += std::to_string(k) + "," + std::to_string(k * 7 % 13) + "\n";
  const std::string full = WriteGz("full.csv.gz", text);
  const std::string bytes = ReadBytes(full);
  const std::string cut = WriteText("cut.csv.gz", bytes.substr(0, bytes.size() / 2));
  ExpectError(ReadRecord(cut, {}), StatusCode::kDataLoss, {cut, "gzip"});
}

TEST(RecordIoErrors, InvalidOptions) {
  ReadOptions o;
  o.sample_rate_hz = -1;
  ExpectError(ReadRecord("x.csv", o), StatusCode::kInvalidArgument, {"sample rate"});
  o = {};
  o.gap_tolerance = 0;
  ExpectError(ReadRecord("x.csv", o), StatusCode::kInvalidArgument, {"gap tolerance"});
}

// ----------------------------------------------------------------------------------------------
// Bad input: binary.

std::string WriteDoubles(const std::string& name, const std::vector<double>& v, const std::string& sidecar) {
  std::string bytes(v.size() * 8, '\0');
  if (!v.empty()) std::memcpy(bytes.data(), v.data(), bytes.size());  // memcpy from a null data() is UB
  const std::string p = WriteText(name, bytes);
  if (!sidecar.empty()) WriteText(name + ".json", sidecar);
  return p;
}

TEST(RecordIoErrors, BinarySizeNotAMultipleOfTheEpoch) {
  const std::string p = WriteDoubles("odd.bin", {1, 2, 3, 4, 5}, R"({"sample_period_s": 1, "gyros": ["a", "b"]})");
  ExpectError(ReadRecord(p, {}), StatusCode::kDataLoss, {p, "size 40 bytes", "8 * 2 = 16"});
  // Gzip data: found at the end of the stream.
  std::string bytes(5 * 8, '\0');
  const std::vector<double> v = {1, 2, 3, 4, 5};
  if (!v.empty()) std::memcpy(bytes.data(), v.data(), bytes.size());  // memcpy from a null data() is UB
  const std::string gz = WriteGz("odd.bin.gz", bytes);
  WriteText("odd.bin.gz.json", R"({"sample_period_s": 1, "gyros": ["a", "b"]})");
  ExpectError(ReadRecord(gz, {}), StatusCode::kDataLoss, {gz, "middle of an epoch", "2 whole epochs", "8 bytes left"});
}

// ReadOptions::allow_missing (vgyro fuse --allow-missing): NaN or empty gyro cells are missing samples,
// returned as NaN and counted; +-Inf, non-numbers and a NaN time stay errors; rate input only.
TEST(RecordIo, MissingSamplesWhenAllowed) {
  ReadOptions ro;
  ro.allow_missing = true;
  const std::string p = WriteText("missing.csv", "t_s,a,b\n0,1,2\n1,nan,2\n2,,NaN\n3,4,5\n");
  TimingReport tr;
  auto r = ReadRecord(p, ro, &tr);
  ASSERT_TRUE(r.ok()) << r.status().message();
  ASSERT_EQ(r->num_epochs(), 4);
  EXPECT_EQ(r->samples(0, 0), 1.0);
  EXPECT_TRUE(std::isnan(r->samples(0, 1)));
  EXPECT_EQ(r->samples(1, 1), 2.0);
  EXPECT_TRUE(std::isnan(r->samples(0, 2)));
  EXPECT_TRUE(std::isnan(r->samples(1, 2)));
  EXPECT_EQ(r->samples(1, 3), 5.0);
  EXPECT_EQ(tr.missing_samples, 3);
  EXPECT_THAT(tr.Summary(), HasSubstr("3 missing samples"));
  // Without the option the same file is an error that names the option.
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument, {p + ":3: ", "column 2 ('a')", "ReadOptions::allow_missing"});
  // Still errors with it.
  for (const std::string cell : {"inf", "-inf", "x"}) {
    const std::string q = WriteText("missing_bad.csv", "t_s,a\n0,1\n1," + cell + "\n");
    ExpectError(ReadRecord(q, ro), StatusCode::kInvalidArgument, {q + ":3: ", "column 2 ('a')"});
  }
  const std::string t = WriteText("missing_t.csv", "t_s,a\n0,1\nnan,2\n");
  ExpectError(ReadRecord(t, ro), StatusCode::kInvalidArgument, {t + ":3: ", "column 1 ('t_s')"});
  const std::string te = WriteText("missing_te.csv", "t_s,a\n0,1\n,2\n");
  ExpectError(ReadRecord(te, ro), StatusCode::kInvalidArgument, {te + ":3: ", "column 1 ('t_s')", "empty cell"});
  ReadOptions angle = ro;
  angle.input = InputKind::kAngle;
  ExpectError(ReadRecord(p, angle), StatusCode::kInvalidArgument, {"rate input only"});
  // Binary: NaN accepted and counted, Inf still an error.
  const std::string b = WriteDoubles("missing.bin", {1, 2, 3, std::nan(""), 5, 6},
                                     R"({"sample_period_s": 1, "gyros": ["a", "b"]})");
  TimingReport tb;
  auto rb = ReadRecord(b, ro, &tb);
  ASSERT_TRUE(rb.ok()) << rb.status().message();
  EXPECT_TRUE(std::isnan(rb->samples(1, 1)));
  EXPECT_EQ(rb->samples(0, 2), 5.0);
  EXPECT_EQ(tb.missing_samples, 1);
  const std::string bi = WriteDoubles("missing_inf.bin", {1, 2, 3, HUGE_VAL, 5, 6},
                                      R"({"sample_period_s": 1, "gyros": ["a", "b"]})");
  ExpectError(ReadRecord(bi, ro), StatusCode::kInvalidArgument, {bi, "epoch 1", "gyro 'b'", "non-finite"});
}

TEST(RecordIoErrors, BinaryNonFinite) {
  const std::string p = WriteDoubles("nan.bin", {1, 2, 3, std::nan(""), 5, 6},
                                     R"({"sample_period_s": 1, "gyros": ["a", "b"]})");
  ExpectError(ReadRecord(p, {}), StatusCode::kInvalidArgument, {p, "epoch 1", "byte 24", "gyro 'b'", "non-finite"});
}

TEST(RecordIoErrors, BinaryEmpty) {
  const std::string p = WriteDoubles("empty.bin", {}, R"({"sample_period_s": 1, "gyros": ["a"]})");
  ExpectError(ReadRecord(p, {}), StatusCode::kOutOfRange, {p, "empty"});
}

TEST(RecordIoErrors, SidecarProblems) {
  const std::string nosc = WriteDoubles("nosidecar.bin", {1, 2}, "");
  ExpectError(ReadRecord(nosc, {}), StatusCode::kNotFound, {nosc + ".json", "missing sidecar"});
  const std::string nogyros = WriteDoubles("nogyros.bin", {1, 2}, R"({"sample_period_s": 1})");
  ExpectError(ReadRecord(nogyros, {}), StatusCode::kInvalidArgument, {nogyros + ".json", "missing key \"gyros\""});
  const std::string noT = WriteDoubles("noT.bin", {1, 2}, R"({"gyros": ["a"]})");
  ExpectError(ReadRecord(noT, {}), StatusCode::kInvalidArgument, {noT + ".json", "missing key \"sample_period_s\""});
  ReadOptions o;
  o.sample_rate_hz = 2;  // the option stands in for the missing key
  auto r = ReadRecord(noT, o);
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->sample_period_s, 0.5);
  const std::string badT = WriteDoubles("badT.bin", {1, 2}, R"({"sample_period_s": -1, "gyros": ["a"]})");
  ExpectError(ReadRecord(badT, {}), StatusCode::kInvalidArgument, {"\"sample_period_s\" must be"});
  const std::string badjson = WriteDoubles("badjson.bin", {1, 2}, R"({"gyros": [)");
  ExpectError(ReadRecord(badjson, {}), StatusCode::kInvalidArgument, {badjson + ".json", "not valid JSON"});
  const std::string mism = WriteDoubles("mism.bin", {1, 2}, R"({"sample_period_s": 1, "gyros": ["a"]})");
  o.sample_rate_hz = 2;
  ExpectError(ReadRecord(mism, o), StatusCode::kInvalidArgument, {mism, "disagrees", "sample_period_s 1 s"});
}

// ----------------------------------------------------------------------------------------------
// Writer errors.

TEST(RecordIoErrors, WriterRejectsBadArguments) {
  ExpectError(RecordWriter::Open("-", {"a"}, 1.0, WriteOptions{RecordFormat::kBinary}), StatusCode::kInvalidArgument,
              {"sidecar"});
  ExpectError(RecordWriter::Open(TempPath("w.csv"), {"a,b"}, 1.0, {}), StatusCode::kInvalidArgument, {"'a,b'"});
  ExpectError(RecordWriter::Open(TempPath("w.csv"), {"a"}, 0.0, {}), StatusCode::kInvalidArgument, {"sample period"});
  ExpectError(RecordWriter::Open("/nonexistent_dir_vgyro/x.csv", {"a"}, 1.0, {}), StatusCode::kNotFound,
              {"/nonexistent_dir_vgyro/x.csv"});
  auto w = RecordWriter::Open(TempPath("w2.csv"), {"a", "b"}, 1.0, {});
  ASSERT_TRUE(w.ok());
  ExpectError((*w)->Append(Eigen::MatrixXd::Zero(3, 2)), StatusCode::kInvalidArgument, {"3 rows, expected 2"});
  EXPECT_TRUE((*w)->Close().ok());
}

}  // namespace
}  // namespace vgyro
