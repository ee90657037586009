#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <doctest/doctest.h>

#include "apps/bench_lwpr.h"

namespace pi2rh {
namespace {

TEST_CASE("cross benchmark (a) meets its target with a fixed seed") {
  // The reference example setting, full length (20 x 1000 samples; about 0.05 s here).
  const LwprCrossResult r = lwpr_cross_fresh(1, 20000, nullptr);
  CAPTURE(r.nmse);
  CAPTURE(r.n_rf);
  CHECK(r.n_data == 20000);
  CHECK(r.nmse <= 0.03);
  CHECK(r.n_rf <= 60);
  CHECK(r.n_rf >= 20);  // w_gen 0.2 with init_D 50 cannot cover [-1, 1]^2 with fewer
}

TEST_CASE("cross benchmark (b) learns the function with full D and meta learning") {
  const LwprCrossResult r = lwpr_cross_epochs(1, 20, nullptr);
  CAPTURE(r.nmse);
  CHECK(r.n_data == 10000);
  CHECK(r.nmse <= 0.06);  // seeds 1-8 give 0.032-0.048 on this implementation
}

TEST_CASE("1-D heteroscedastic: the confidence band widens with the noise") {
  const LwprHeteroResult r = lwpr_hetero_1d(1, 20, nullptr);
  CAPTURE(r.conf_resolved_low);
  CAPTURE(r.conf_resolved_high);
  CAPTURE(r.var_resolved_low);
  CAPTURE(r.var_resolved_high);
  CHECK(r.band_widens());
  // The noise variance grows from about 0.16 to 0.64 between the two parts; the mixture
  // variance must follow at least part of that.
  CHECK(r.var_resolved_high > 1.3 * r.var_resolved_low);
  CHECK(r.nmse < 0.05);
}

TEST_CASE("run_lwpr_cross_benchmark prints a table, writes JSON and reports success") {
  const auto json = std::filesystem::temp_directory_path() / "pi2rh_lwpr_cross_test.json";
  std::ostringstream out;
  CHECK(run_lwpr_cross_benchmark(out, json.string(), 1) == 0);
  CHECK(out.str().find("(a) 20x1000") != std::string::npos);
  std::ifstream f(json);
  std::stringstream text;
  text << f.rdbuf();
  CHECK(text.str().find("\"benchmark\": \"lwpr_cross\"") != std::string::npos);
  CHECK(text.str().find("\"pass\": true\n}") != std::string::npos);
  std::filesystem::remove(json);
}

}  // namespace
}  // namespace pi2rh
