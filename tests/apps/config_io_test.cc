#include "apps/config_io.h"

#include <filesystem>
#include <fstream>
#include <string>

#include <doctest/doctest.h>

namespace pi2rh {
namespace {

std::string write_tmp(const std::string& name, const std::string& text) {
  const std::string p = (std::filesystem::temp_directory_path() / ("pi2rh_cfg_" + name)).string();
  std::ofstream(p) << text;
  return p;
}

std::string load_error(const std::string& text) {
  try {
    (void)load_task(write_tmp("t.yaml", text));
  } catch (const ConfigError& e) {
    return e.what();
  }
  return {};
}

const char* kGood = R"(
laps: 2
arena: {x_m: [-2, 2], y_m: [-2, 2], z_max_m: 2.5}
waypoints_m: [[0, 0, 1], [1, 0, 1]]
obstacles: [{x_m: 0.5, y_m: 0.8, radius_m: 0.1}]
cost: {w_z: 5}
)";

TEST_CASE("the paper task file loads with its layout and weights") {
  const Task t = load_task("configs/tasks/paper.yaml");
  CHECK(t.n_waypoints == 3);
  CHECK(t.arena.n_obstacles == 3);
  CHECK(t.laps == 4);
  CHECK(t.switch_radius_m == doctest::Approx(0.25f));
  CHECK(t.cost.w_z == doctest::Approx(10.0f));
  CHECK(t.cost.w_obstacle == doctest::Approx(100.0f));
  CHECK(t.cost.control_cost_scale == 0.0f);
}

TEST_CASE("a small task file loads; unspecified values keep their defaults") {
  const Task t = load_task(write_tmp("good.yaml", kGood));
  CHECK(t.laps == 2);
  CHECK(t.cost.w_z == doctest::Approx(5.0f));
  CHECK(t.cost.w_xy == doctest::Approx(1.0f));
  CHECK(t.arena.x_min_m == doctest::Approx(-2.0f));
}

TEST_CASE("bad task files give a message naming the problem") {
  CHECK(load_error("laps: [1").find("malformed YAML") != std::string::npos);
  CHECK(load_error("laps: 2\n").find("arena") != std::string::npos);
  std::string s = kGood;
  CHECK(load_error(s + "lapz: 3\n").find("unknown key 'lapz'") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("laps: 2"), 7, "laps: 0"))
            .find("laps") != std::string::npos);
  CHECK(load_error(
            std::string(kGood).replace(std::string(kGood).find("[1, 0, 1]"), 9, "[0.5, 0.8, 1]"))
            .find("obstacle") != std::string::npos);
  CHECK(
      load_error(std::string(kGood).replace(std::string(kGood).find("[-2, 2], y_m"), 7, "[2, -2]"))
          .find("min < max") != std::string::npos);
  CHECK(load_error(std::string(kGood).replace(std::string(kGood).find("w_z: 5"), 6, "w_z: abc"))
            .find("wrong type") != std::string::npos);
  try {
    (void)load_task("/nonexistent/task.yaml");
    FAIL("no error for a missing file");
  } catch (const ConfigError& e) {
    CHECK(std::string(e.what()).find("not found") != std::string::npos);
  }
}

TEST_CASE("controller and simulator files are validated") {
  OptimizerConfig oc;
  load_optimizer_config(write_tmp("c.yaml", "rollouts: 500\nnoise_std: [1, 1, 0.5, 0.1]\n"), &oc);
  CHECK(oc.rollouts == 500);
  CHECK(oc.noise_std[3] == doctest::Approx(0.1f));
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("c2.yaml", "rollouts: -3\n"), &oc), ConfigError);
  CHECK_THROWS_AS(load_optimizer_config(write_tmp("c3.yaml", "noise_std: [1, 2]\n"), &oc),
                  ConfigError);
  TruthSimConfig t;
  MocapSimConfig m;
  MocapEstimatorConfig e;
  load_sim_config(write_tmp("s.yaml", "ideal: true\nmocap: {latency_ms: 12}\n"), &t, &m, &e);
  CHECK_FALSE(t.drag.enabled);
  CHECK(m.latency_ms == doctest::Approx(12.0));
  CHECK_THROWS_AS(load_sim_config(write_tmp("s2.yaml", "mocap: {rate_hz: -1}\n"), &t, &m, &e),
                  ConfigError);
}

}  // namespace
}  // namespace pi2rh
