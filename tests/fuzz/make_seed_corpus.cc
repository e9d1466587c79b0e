// Builds the seed corpora of the fuzz targets from the tests' reference data (run_fuzzers.sh runs it):
//   make_seed_corpus DATA_DIR SOURCE_DIR OUT_DIR   ->   OUT_DIR/{csv,binary,model}/seed_*
// (DATA_DIR: SOURCE_DIR/tests/data)
// csv:    the first lines of every text record under DATA_DIR (gzip files decompressed), as
//         they are and gzip-compressed again, each with a few option bytes (fuzz_util.h, DecodeFlags).
// binary: those heads that the CSV reader accepts, written by the library's binary writer, framed as
//         option byte + sidecar + NUL + data (fuzz_binary_reader.cc).
// model:  SOURCE_DIR/docs/examples/*.json, the reference 6-gyro model, and the true model of
//         DATA_DIR/synimu_vz6 (vz6_truth.txt: per-sample R_d, Q_d at T = 1 s), whole and a subset.
// Exit 1 when a corpus would be empty.
#include <dirent.h>
#include <zlib.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "vgyro/core/record_io.h"
#include "vgyro/models/array_noise_model.h"
#include "vgyro/models/model_io.h"

namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

std::vector<std::string> ListDir(const std::string& dir) {
  std::vector<std::string> out;
  DIR* d = opendir(dir.c_str());
  if (d == nullptr) return out;
  while (dirent* e = readdir(d)) {
    const std::string n = e->d_name;
    if (n != "." && n != "..") out.push_back(n);
  }
  closedir(d);
  std::sort(out.begin(), out.end());
  return out;
}

// The first max_lines lines of a (possibly gzip) text file.
std::string HeadLines(const std::string& path, int max_lines) {
  gzFile f = gzopen(path.c_str(), "rb");
  if (f == nullptr) return {};
  std::string out;
  char buf[4096];
  int lines = 0;
  while (lines < max_lines && gzgets(f, buf, sizeof buf) != nullptr) {
    out += buf;
    if (!out.empty() && out.back() == '\n') ++lines;
    if (out.size() > 6000) break;
  }
  gzclose(f);
  return out;
}

std::string Gzip(const std::string& text) {
  z_stream zs{};
  if (deflateInit2(&zs, 6, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) return {};
  std::string out(deflateBound(&zs, text.size()) + 32, '\0');
  zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(text.data()));
  zs.avail_in = static_cast<uInt>(text.size());
  zs.next_out = reinterpret_cast<Bytef*>(&out[0]);
  zs.avail_out = static_cast<uInt>(out.size());
  deflate(&zs, Z_FINISH);
  out.resize(zs.total_out);
  deflateEnd(&zs);
  return out;
}

std::string ReadFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int g_written = 0;
void WriteSeed(const std::string& dir, const std::string& name, const std::string& bytes) {
  std::ofstream out(dir + "/seed_" + name, std::ios::binary);
  out << bytes;
  if (out) ++g_written;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::cerr << "usage: make_seed_corpus DATA_DIR SOURCE_DIR OUT_DIR\n";
    return 2;
  }
  const std::string data = argv[1], source = argv[2], out = argv[3];
  const std::string csv_dir = out + "/csv", bin_dir = out + "/binary", model_dir = out + "/model";
  for (const auto& d : {out, csv_dir, bin_dir, model_dir}) {
    if (std::system(("mkdir -p '" + d + "'").c_str()) != 0) return 1;
  }
  int n_csv = 0, n_bin = 0, n_model = 0;

  // Record heads from every data set.
  for (const auto& set : ListDir(data)) {
    for (const auto& file : ListDir(data + "/" + set)) {
      const bool text_record = EndsWith(file, ".csv") || EndsWith(file, ".csv.gz") || EndsWith(file, ".DAT") ||
                               EndsWith(file, ".dat") || (EndsWith(file, ".txt") && file.rfind("LICENSE", 0) != 0);
      if (!text_record) continue;
      const std::string head = HeadLines(data + "/" + set + "/" + file, 40);
      if (head.empty()) continue;
      const std::string base = set + "_" + file;
      // Option bytes: defaults; --sample-rate 100 with chunk 7; deg/s angle input with chunk 1;
      // column g1 with chunk 64.
      const unsigned char flags[] = {0x00, 0x01 | (3 << 5), 0x02 | 0x08, 0x10 | (4 << 5)};
      for (unsigned char fl : flags) {
        WriteSeed(csv_dir, base + "_f" + std::to_string(fl), std::string(1, static_cast<char>(fl)) + head);
        ++n_csv;
      }
      WriteSeed(csv_dir, base + "_gz", std::string(1, '\x01') + Gzip(head));
      ++n_csv;

      // The same head as a binary record, if the CSV reader takes it (1 Hz when it has no time column).
      const std::string tmp = out + "/.tmp_head.csv";
      { std::ofstream(tmp, std::ios::binary) << head; }
      vgyro::ReadOptions ro;
      ro.format = vgyro::RecordFormat::kCsv;
      auto rec = vgyro::ReadRecord(tmp, ro);
      if (!rec.ok()) {
        ro.sample_rate_hz = 1.0;
        rec = vgyro::ReadRecord(tmp, ro);
      }
      std::remove(tmp.c_str());
      if (!rec.ok()) continue;
      const Eigen::Index n = std::min<Eigen::Index>(rec->num_epochs(), 24);
      vgyro::GyroRecord small = *rec;
      small.samples = rec->samples.leftCols(n);
      small.time_s.resize(0);
      const std::string bin = out + "/.tmp_head.bin";
      vgyro::WriteOptions wo;
      wo.format = vgyro::RecordFormat::kBinary;
      if (!vgyro::WriteRecord(small, bin, wo).ok()) continue;
      const std::string sidecar = ReadFile(vgyro::SidecarPath(bin));
      const std::string payload = ReadFile(bin);
      std::remove(bin.c_str());
      std::remove(vgyro::SidecarPath(bin).c_str());
      WriteSeed(bin_dir, base, std::string(1, '\0') + sidecar + std::string(1, '\0') + payload);
      WriteSeed(bin_dir, base + "_gz_chunk3", std::string(1, static_cast<char>(2 << 5)) + sidecar + std::string(1, '\0') + Gzip(payload));
      n_bin += 2;
    }
  }

  // Models.
  for (const auto& file : ListDir(source + "/docs/examples")) {
    if (!EndsWith(file, ".json")) continue;
    WriteSeed(model_dir, file, std::string(1, '\0') + ReadFile(source + "/docs/examples/" + file));
    ++n_model;
  }
  WriteSeed(model_dir, "reference6", std::string(1, '\0') + vgyro::ModelToJson(vgyro::ReferenceSixGyroModel()));
  ++n_model;
  {
    std::ifstream in(data + "/synimu_vz6/vz6_truth.txt");
    std::string line;
    std::vector<double> r_d;
    std::vector<std::vector<double>> q_rows;
    while (std::getline(in, line)) {
      std::istringstream ls(line);
      std::string key;
      ls >> key;
      std::vector<double> v;
      for (double x; ls >> x;) v.push_back(x);
      if (key == "R_d") r_d = v;
      if (key == "Q_d") q_rows.push_back(v);
    }
    const int g = static_cast<int>(r_d.size());
    if (g > 0 && static_cast<int>(q_rows.size()) == g) {
      Eigen::MatrixXd R = Eigen::VectorXd::Map(r_d.data(), g).asDiagonal();
      Eigen::MatrixXd Q(g, g);
      for (int i = 0; i < g; ++i) {
        for (int j = 0; j < g; ++j) Q(i, j) = q_rows[static_cast<size_t>(i)].at(static_cast<size_t>(j));
      }
      auto m = vgyro::ArrayNoiseModel::FromPerSample(1.0, R, Q);
      if (m.ok()) {
        WriteSeed(model_dir, "vz6_truth", std::string(1, '\0') + vgyro::ModelToJson(*m));
        auto sub = m->Subset({2, 0});
        if (sub.ok()) WriteSeed(model_dir, "vz6_truth_sub", std::string(1, '\x01') + vgyro::ModelToJson(*sub));
        n_model += 2;
      } else {
        std::cerr << "make_seed_corpus: vz6 truth model: " << m.status().ToString() << "\n";
      }
    }
  }
  std::cout << "make_seed_corpus: " << n_csv << " csv, " << n_bin << " binary, " << n_model << " model seeds in "
            << out << "\n";
  return (n_csv > 0 && n_bin > 0 && n_model > 0) ? 0 : 1;
}
