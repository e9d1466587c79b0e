#include "vgyro/models/array_geometry_io.h"

#include <cmath>
#include <fstream>
#include <iterator>
#include <sstream>

#include <Eigen/LU>
#include <nlohmann/json.hpp>

namespace vgyro {
namespace {

using nlohmann::json;

Status Err(const std::string& source, const std::string& key, const std::string& what) {
  return InvalidArgumentError(source + ": " + key + ": " + what);
}

StatusOr<std::vector<std::string>> Strings(const json& j, const std::string& source, const std::string& key,
                                           size_t expected) {
  if (!j.is_array()) return Err(source, key, "must be an array of strings");
  if (expected > 0 && j.size() != expected) {
    return Err(source, key, "must have " + std::to_string(expected) + " entries, has " + std::to_string(j.size()));
  }
  std::vector<std::string> out;
  for (const json& e : j) {
    if (!e.is_string()) return Err(source, key, "must hold strings");
    out.push_back(e.get<std::string>());
  }
  return out;
}

StatusOr<Eigen::VectorXd> Numbers(const json& j, const std::string& source, const std::string& key, size_t n) {
  if (!j.is_array() || j.size() != n) return Err(source, key, "must be an array of " + std::to_string(n) + " numbers");
  Eigen::VectorXd v(static_cast<Eigen::Index>(n));
  for (size_t i = 0; i < n; ++i) {
    if (!j[i].is_number()) return Err(source, key + "[" + std::to_string(i) + "]", "is not a number");
    v(static_cast<Eigen::Index>(i)) = j[i].get<double>();
    if (!std::isfinite(v(static_cast<Eigen::Index>(i)))) return Err(source, key, "must be finite");
  }
  return v;
}

StatusOr<Eigen::Matrix3d> Mounting(const json& imu, const std::string& source, const std::string& key) {
  int given = 0;
  for (const char* k : {"rotation", "axes", "rpy_deg"}) given += imu.contains(k) ? 1 : 0;
  if (given != 1) return Err(source, key, "needs exactly one of \"rotation\", \"axes\", \"rpy_deg\"");
  Eigen::Matrix3d C;
  if (imu.contains("rotation")) {
    const json& r = imu.at("rotation");
    if (!r.is_array() || r.size() != 3) return Err(source, key + ".rotation", "must be 3 rows of 3 numbers");
    for (size_t a = 0; a < 3; ++a) {
      VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd row, Numbers(r[a], source, key + ".rotation[" + std::to_string(a) + "]", 3));
      C.row(static_cast<Eigen::Index>(a)) = row.transpose();
    }
    const double orth = (C * C.transpose() - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
    if (orth > 1e-4) {
      return Err(source, key + ".rotation", "not orthonormal (max |C C' - I| = " + std::to_string(orth) + ")");
    }
    if (C.determinant() < 0) {
      return Err(source, key + ".rotation", "determinant -1: a reflection, not a rotation (check an axis sign)");
    }
  } else if (imu.contains("axes")) {
    VGYRO_ASSIGN_OR_RETURN(std::vector<std::string> axes, Strings(imu.at("axes"), source, key + ".axes", 3));
    auto c = RotationFromAxes(axes);
    if (!c.ok()) return Err(source, key + ".axes", c.status().message());
    C = *c;
    if (C.determinant() < 0) {
      return Err(source, key + ".axes", "the signed permutation has determinant -1 (a reflection, not a rotation)");
    }
  } else {
    VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd rpy, Numbers(imu.at("rpy_deg"), source, key + ".rpy_deg", 3));
    C = RotationFromRpyDeg(rpy(0), rpy(1), rpy(2));
  }
  return C;
}

}  // namespace

StatusOr<ArrayGeometry> ArrayGeometryFromJson(const std::string& text, const std::string& source) {
  json j;
  try {
    j = json::parse(text);
  } catch (const json::exception& e) {
    return InvalidArgumentError(source + ": not valid JSON (" + e.what() + ")");
  }
  try {
    if (!j.is_object()) return InvalidArgumentError(source + ": an array file must be a JSON object");
    if (!j.contains("format") || j.at("format") != "vgyro-array") {
      return Err(source, "format", "must be \"vgyro-array\"");
    }
    if (!j.contains("version") || j.at("version") != 1) return Err(source, "version", "this reader knows version 1");
    for (auto it = j.begin(); it != j.end(); ++it) {
      const std::string& k = it.key();
      if (k != "format" && k != "version" && k != "imus" && k != "gyros" && k != "single_axis" && k != "comment") {
        return Err(source, k, "unknown key (expected imus, gyros, single_axis, comment)");
      }
    }
    std::vector<std::string> names;
    std::vector<Eigen::RowVectorXd> rows;
    std::vector<ImuMounting> imus;
    if (j.contains("single_axis")) {
      if (j.contains("imus") || j.contains("gyros")) {
        return Err(source, "single_axis", "describes a rank-1 array on its own (no imus or gyros with it)");
      }
      const json& s = j.at("single_axis");
      if (!s.is_object() || !s.contains("columns")) return Err(source, "single_axis", "needs \"columns\"");
      VGYRO_ASSIGN_OR_RETURN(names, Strings(s.at("columns"), source, "single_axis.columns", 0));
      if (names.empty()) return Err(source, "single_axis.columns", "is empty");
      Eigen::VectorXd signs = Eigen::VectorXd::Ones(static_cast<Eigen::Index>(names.size()));
      if (s.contains("signs")) {
        VGYRO_ASSIGN_OR_RETURN(signs, Numbers(s.at("signs"), source, "single_axis.signs", names.size()));
        for (Eigen::Index i = 0; i < signs.size(); ++i) {
          if (signs(i) != 1.0 && signs(i) != -1.0) return Err(source, "single_axis.signs", "entries must be 1 or -1");
        }
      }
      auto g = ArrayGeometry::Create(names, signs, {});
      if (!g.ok()) return g.status().WithPrefix(source + ": ");
      return g;
    }
    if (j.contains("imus")) {
      const json& a = j.at("imus");
      if (!a.is_array()) return Err(source, "imus", "must be an array of objects");
      for (size_t i = 0; i < a.size(); ++i) {
        const std::string key = "imus[" + std::to_string(i) + "]";
        const json& imu = a[i];
        if (!imu.is_object()) return Err(source, key, "must be an object");
        if (!imu.contains("columns")) return Err(source, key, "missing \"columns\" (the record columns of x, y, z)");
        VGYRO_ASSIGN_OR_RETURN(std::vector<std::string> cols, Strings(imu.at("columns"), source, key + ".columns", 3));
        ImuMounting mnt;
        mnt.name = imu.contains("name") && imu.at("name").is_string() ? imu.at("name").get<std::string>()
                                                                       : "imu" + std::to_string(i);
        VGYRO_ASSIGN_OR_RETURN(mnt.chip_from_body, Mounting(imu, source, key));
        for (int ax = 0; ax < 3; ++ax) {
          mnt.rows[ax] = static_cast<int>(names.size());
          names.push_back(cols[static_cast<size_t>(ax)]);
          rows.push_back(mnt.chip_from_body.row(ax));
        }
        imus.push_back(mnt);
      }
    }
    if (j.contains("gyros")) {
      const json& a = j.at("gyros");
      if (!a.is_array()) return Err(source, "gyros", "must be an array of objects");
      for (size_t i = 0; i < a.size(); ++i) {
        const std::string key = "gyros[" + std::to_string(i) + "]";
        if (!a[i].is_object() || !a[i].contains("column") || !a[i].at("column").is_string()) {
          return Err(source, key, "needs \"column\" (a string) and \"axis\"");
        }
        if (!a[i].contains("axis")) return Err(source, key, "missing \"axis\" (unit vector in the body frame)");
        VGYRO_ASSIGN_OR_RETURN(Eigen::VectorXd h, Numbers(a[i].at("axis"), source, key + ".axis", 3));
        if (std::abs(h.norm() - 1.0) > 1e-3) {
          return Err(source, key + ".axis", "norm " + std::to_string(h.norm()) + " is not 1 (give a unit vector)");
        }
        names.push_back(a[i].at("column").get<std::string>());
        rows.push_back((h / h.norm()).transpose());
      }
    }
    if (names.empty()) return InvalidArgumentError(source + ": no gyros (give imus, gyros or single_axis)");
    Eigen::MatrixXd H(static_cast<Eigen::Index>(rows.size()), 3);
    for (size_t r = 0; r < rows.size(); ++r) H.row(static_cast<Eigen::Index>(r)) = rows[r];
    auto g = ArrayGeometry::Create(names, H, imus);
    if (!g.ok()) return g.status().WithPrefix(source + ": ");
    return g;
  } catch (const json::exception& e) {
    return InvalidArgumentError(source + ": " + e.what());
  }
}

std::string ArrayGeometryToJson(const ArrayGeometry& geometry) {
  json j;
  j["format"] = "vgyro-array";
  j["version"] = 1;
  if (geometry.dimension() == 1) {
    json s;
    s["columns"] = geometry.gyro_names();
    std::vector<double> signs;
    for (int i = 0; i < geometry.num_gyros(); ++i) signs.push_back(geometry.H()(i, 0));
    s["signs"] = signs;
    j["single_axis"] = s;
    return j.dump(2) + "\n";
  }
  std::vector<bool> in_imu(static_cast<size_t>(geometry.num_gyros()), false);
  json imus = json::array();
  for (const ImuMounting& imu : geometry.imus()) {
    json o;
    o["name"] = imu.name;
    json cols = json::array(), rot = json::array();
    for (int a = 0; a < 3; ++a) {
      cols.push_back(geometry.gyro_names()[static_cast<size_t>(imu.rows[a])]);
      in_imu[static_cast<size_t>(imu.rows[a])] = true;
      rot.push_back({imu.chip_from_body(a, 0), imu.chip_from_body(a, 1), imu.chip_from_body(a, 2)});
    }
    o["columns"] = cols;
    o["rotation"] = rot;
    imus.push_back(o);
  }
  json gyros = json::array();
  for (int i = 0; i < geometry.num_gyros(); ++i) {
    if (in_imu[static_cast<size_t>(i)]) continue;
    json o;
    o["column"] = geometry.gyro_names()[static_cast<size_t>(i)];
    o["axis"] = {geometry.H()(i, 0), geometry.H()(i, 1), geometry.H()(i, 2)};
    gyros.push_back(o);
  }
  if (!imus.empty()) j["imus"] = imus;
  if (!gyros.empty()) j["gyros"] = gyros;
  return j.dump(2) + "\n";
}

StatusOr<ArrayGeometry> LoadArrayGeometry(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFoundError(path + ": cannot open array file");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return ArrayGeometryFromJson(text, path);
}

}  // namespace vgyro
