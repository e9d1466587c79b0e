// libFuzzer target: the model JSON loader, vgyro/models/model_io.h.
// Input: byte 0 bit 0 = ModelReadOptions::allow_non_psd, then the JSON text.
// Properties: no crash / sanitizer report; an accepted model has T finite > 0, finite symmetric R and Q
// of matching size and g names, is PSD unless allowed not to be; ModelToJson then ModelFromJson gives
// it back exactly; the bounds, Subset and the simulator run on it without crashing.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include <Eigen/Core>

#include "fuzz_util.h"
#include "vgyro/models/model_io.h"
#include "vgyro/models/simulator.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, size_t size) {
  if (size < 1) return 0;
  vgyro::ModelReadOptions options;
  options.allow_non_psd = (data[0] & 1u) != 0;
  const std::string text(reinterpret_cast<const char*>(data + 1), size - 1);
  auto model = vgyro::ModelFromJson(text, "fuzz.json", options);
  if (!model.ok()) {
    FUZZ_CHECK(!model.status().message().empty(), "error without a message");
    return 0;
  }
  const int g = model->num_gyros();
  FUZZ_CHECK(g > 0, "accepted a model without gyros");
  FUZZ_CHECK(std::isfinite(model->sample_period_s()) && model->sample_period_s() > 0, "sample period");
  FUZZ_CHECK(model->R_rad2_per_s().rows() == g && model->R_rad2_per_s().cols() == g, "R size");
  FUZZ_CHECK(model->Q_rad2_per_s3().rows() == g && model->Q_rad2_per_s3().cols() == g, "Q size");
  FUZZ_CHECK(model->R_rad2_per_s().allFinite() && model->Q_rad2_per_s3().allFinite(), "non-finite R or Q");
  FUZZ_CHECK(model->R_rad2_per_s() == model->R_rad2_per_s().transpose(), "R not symmetric");
  FUZZ_CHECK(model->Q_rad2_per_s3() == model->Q_rad2_per_s3().transpose(), "Q not symmetric");
  FUZZ_CHECK(static_cast<int>(model->gyro_names().size()) == g, "names");
  FUZZ_CHECK(options.allow_non_psd || model->is_psd(), "accepted a non-PSD model without allow_non_psd");
  FUZZ_CHECK(model->R_rad2_per_s().diagonal().minCoeff() >= 0 && model->Q_rad2_per_s3().diagonal().minCoeff() >= 0,
             "accepted a negative variance");
  FUZZ_CHECK(g <= options.max_gyros, "accepted more gyros than ModelReadOptions::max_gyros");
  FUZZ_CHECK(model->extra_terms().empty() || static_cast<int>(model->extra_terms().size()) == g, "terms size");

  const std::string json = vgyro::ModelToJson(*model);
  auto back = vgyro::ModelFromJson(json, "roundtrip.json", options);
  FUZZ_CHECK(back.ok(), "re-reading the written model failed: " + back.status().ToString());
  FUZZ_CHECK(back->sample_period_s() == model->sample_period_s(), "round trip changed T");
  FUZZ_CHECK(back->R_rad2_per_s() == model->R_rad2_per_s(), "round trip changed R");
  FUZZ_CHECK(back->Q_rad2_per_s3() == model->Q_rad2_per_s3(), "round trip changed Q");
  FUZZ_CHECK(back->gyro_names() == model->gyro_names(), "round trip changed the names");
  FUZZ_CHECK(back->is_psd() == model->is_psd(), "round trip changed is_psd");

  (void)model->DriftBound();
  (void)model->ArwBound();
  (void)model->Subset({g - 1});
  if (model->is_psd()) {
    auto sim = vgyro::ArraySimulator::Create(*model, {});
    if (sim.ok()) {
      Eigen::MatrixXd y(g, 4);
      sim->Generate(y);
    }
  }
  return 0;
}
