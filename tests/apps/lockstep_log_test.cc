// The lockstep log: each row's command is the one the vehicle flew over the interval after the
// row, and the CSV and the in-memory flight log hold the same rows.
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include <doctest/doctest.h>

#include "apps/config_io.h"
#include "apps/lockstep.h"

namespace pi2rh {
namespace {

constexpr TimeNs kPeriod = 20'000'000;  // LockstepConfig's default control period

// An optimizer whose plans encode when they were made: step s of the plan stamped t0 commands a
// roll rate value(t0, s). Records every stamp it was called with.
class StampOptimizer final : public Optimizer {
 public:
  static float value(TimeNs t0, int s) {
    return 0.01f * static_cast<float>((t0 / kPeriod) % 5) + 0.002f * static_cast<float>(s);
  }
  void reset() noexcept override {}
  Status plan(const Stamped<State>& state, const Goal&, Stamped<Plan>* out) noexcept override {
    calls.push_back(state.measured_ns);
    out->value.t0_ns = state.measured_ns;
    out->value.dt_ns = kPeriod;
    out->value.steps = 50;
    for (int s = 0; s < 50; ++s) {
      out->value.u[s] = Control{};
      out->value.u[s][kCmdP] = value(state.measured_ns, s);
      out->value.u[s][kThrust] = QuadParams{}.hover_thrust_n();
    }
    out->measured_ns = state.measured_ns;
    return Status::kOk;
  }
  const OptimizerStats& stats() const noexcept override { return stats_; }
  const char* backend_name() const noexcept override { return "stamp"; }
  std::vector<TimeNs> calls;

 private:
  OptimizerStats stats_;
};

std::vector<std::vector<double>> parse_csv(const std::string& text, std::vector<std::string>* hdr,
                                           std::vector<std::string>* modes) {
  std::istringstream in(text);
  std::string line;
  std::getline(in, line);
  std::stringstream hs(line);
  for (std::string h; std::getline(hs, h, ',');) hdr->push_back(h);
  std::vector<std::vector<double>> rows;
  while (std::getline(in, line)) {
    std::vector<double> r;
    modes->push_back(line.substr(line.rfind(',') + 1));  // the last column: the commander's mode
    std::stringstream ls(line);
    for (std::string v; std::getline(ls, v, ',');) {
      char* end = nullptr;
      const double d = std::strtod(v.c_str(), &end);
      r.push_back(end == v.c_str() ? std::nan("") : d);  // contact and mode are names
    }
    rows.push_back(r);
  }
  return rows;
}

TEST_CASE("a log row's command is the mean command flown until the next row") {
  LockstepConfig c;
  c.task = load_task("tests/apps/data/wide_gates.yaml");
  c.task.max_time_s = 1.5f;
  c.truth = TruthSimConfig::ideal();
  // 6 ms is a whole number of 2 ms runner steps, so the new plan takes over exactly 6 ms after
  // the row: the interval is 3 runner steps of the previous plan's step 1, then 7 of the new
  // plan's step 0.
  c.compute_latency_ms = 6.0;
  StampOptimizer opt;
  std::ostringstream csv;
  csv.precision(9);
  FlightLog flight;
  const TrialResult r = run_trial(c, opt, 0, 1, &csv, nullptr, &flight);
  REQUIRE(r.timed_out);

  std::vector<std::string> hdr, modes;
  const auto rows = parse_csv(csv.str(), &hdr, &modes);
  REQUIRE(hdr.size() == 1 + 2 * kStateDim + kControlDim + 5);
  REQUIRE(hdr.back() == "mode");
  const size_t c_p = 1 + 2 * kStateDim;
  REQUIRE(hdr[c_p] == "cmd_p");
  REQUIRE(rows.size() == flight.t_s.size());

  auto called = [&](TimeNs t) {
    for (TimeNs s : opt.calls)
      if (s == t) return true;
    return false;
  };
  int checked = 0;
  for (size_t i = 0; i + 1 < rows.size(); ++i) {
    const TimeNs t = static_cast<TimeNs>(std::llround(rows[i][0] * 1e9));
    CHECK(t == static_cast<TimeNs>(i) * kPeriod);
    // Before the estimate is valid, and while the commander holds at the start until its
    // hand-back count of plans has arrived, the rows carry hover commands.
    if (!called(t) || !called(t - kPeriod) || modes[i] != "flying") continue;
    const double expected =
        (3.0 * StampOptimizer::value(t - kPeriod, 1) + 7.0 * StampOptimizer::value(t, 0)) / 10.0;
    // Float commands averaged in double and printed with 9 digits: exact to ~1e-9.
    CHECK(std::abs(rows[i][c_p] - expected) < 1e-8);
    ++checked;
  }
  // Rows every 20 ms up to 1480 ms (the trial stops at 1.5 s); the commander flies from 146 ms (the
  // third plan, made at 140 ms, arrives 6 ms later), so the rows from 160 ms to 1460 ms (the last
  // row's interval is never flown): 66 of them.
  CHECK(checked == 66);

  // The CSV and the in-memory flight log are the same rows.
  for (size_t i = 0; i < rows.size(); ++i) {
    CHECK(rows[i][0] == doctest::Approx(flight.t_s[i]).epsilon(1e-9));
    for (int k = 0; k < kStateDim; ++k)
      CHECK(rows[i][1 + k] == doctest::Approx(flight.x[i][k]).epsilon(1e-7));
    for (int k = 0; k < kControlDim; ++k)
      CHECK(rows[i][c_p + k] == doctest::Approx(flight.u[i][k]).epsilon(1e-7));
  }
}

}  // namespace
}  // namespace pi2rh
