// The LWPR-learned dynamics model: trained on the analytic model's accelerations it must
// reproduce the analytic model; model files round-trip and reject damage.
#include "models/lwpr_model.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <span>

#include <doctest/doctest.h>

#include "models/analytic_model.h"
#include "models/lwpr_dynamics_file.h"
#include "tests/learning/alloc_probe.h"

namespace pi2rh {
namespace {

LwprDynamics train_on_analytic(int samples) {
  LwprDynamics d;
  LwprConfig c;
  c.n_in = 4;
  c.n_out = 3;
  c.init_D_spherical = 8.0;  // ~30 RFs per output: fits the cos(phi)cos(theta) curvature
  c.init_alpha = 50.0;
  c.w_gen = 0.2;
  c.norm_in = {1.0, 1.0, 1.0, 0.2};
  REQUIRE(d.model.configure(c) == Status::kOk);
  AnalyticModel m;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> ang(-0.4, 0.4), thr(0.2, 0.4);
  for (int i = 0; i < samples; ++i) {
    float x[kStateDim] = {};
    float u[kControlDim] = {};
    x[kRoll] = static_cast<float>(ang(rng));
    x[kPitch] = static_cast<float>(ang(rng));
    x[kYaw] = static_cast<float>(ang(rng));
    u[kThrust] = static_cast<float>(thr(rng));
    float xd[kStateDim];
    m.derivative(x, u, xd);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    const double out[3] = {xd[kVx], xd[kVy], xd[kVz]};
    REQUIRE(d.model.update(in, out) == Status::kOk);
  }
  return d;
}

std::string read_all(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// The message of the LwprFileError that loading `content` throws; "" if it loads. Any other
// exception type fails the test (std::bad_alloc included).
std::string load_error(const std::string& content) {
  const std::string q =
      (std::filesystem::temp_directory_path() / "pi2rh_dyn_test_crafted.model").string();
  std::ofstream(q, std::ios::binary | std::ios::trunc) << content;
  std::string e;
  try {
    (void)load_lwpr_dynamics(q);
  } catch (const LwprFileError& err) {
    e = err.what();
  }
  std::filesystem::remove(q);
  return e;
}

TEST_CASE("LWPR trained on analytic accelerations flies like the analytic model") {
  const LwprDynamics d = train_on_analytic(20000);
  const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
  REQUIRE_FALSE(r.wide);
  const AnalyticModel a;
  float xa[kStateDim] = {}, xl[kStateDim] = {};
  xa[kPz] = xl[kPz] = 1.0f;
  // 1 s of a gentle manoeuvre inside the training range.
  for (int t = 0; t < 50; ++t) {
    const float u[kControlDim] = {0.8f * std::sin(0.3f * t), 0.6f * std::cos(0.2f * t), 0.1f,
                                  0.30f};
    a.step(xa, u, 0.02f, nullptr);
    r.model4.step(xl, u, 0.02f, nullptr);
  }
  // Accelerations learned to ~0.1 m/s^2 RMS over the training box: 1-s drift below 0.1 m.
  for (int i = 0; i < 3; ++i) {
    MESSAGE("axis " << i << ": analytic " << xa[kPx + i] << ", lwpr " << xl[kPx + i] << ", att "
                    << xa[kRoll + i]);
    CHECK(std::abs(xa[kPx + i] - xl[kPx + i]) < 0.1f);
  }
  // The attitude path is analytic in both models: identical.
  for (int i = kRoll; i <= kRateR; ++i) CHECK(xa[i] == doctest::Approx(xl[i]).epsilon(1e-5));
  // Sampled sub-rollout noise perturbs by the predicted standard deviation (small here).
  float xn[kStateDim] = {};
  xn[kPz] = 1.0f;
  const float u[kControlDim] = {0, 0, 0, 0.3f};
  const float noise[3] = {1.f, 1.f, 1.f};
  float xm[kStateDim] = {};
  xm[kPz] = 1.0f;
  r.model4.step(xn, u, 0.02f, noise);
  r.model4.step(xm, u, 0.02f, nullptr);
  CHECK(xn[kVz] != xm[kVz]);
  CHECK(std::abs(xn[kVz] - xm[kVz]) < 0.02f);
}

TEST_CASE("the tile step equals the per-rollout step") {
  for (const char* in : {"roll,pitch,yaw,thrust", "roll,pitch,yaw,thrust,vx,vy,vz"}) {
    LwprDynamics d;
    d.inputs = parse_lwpr_inputs(in);
    LwprConfig c;
    c.n_in = d.inputs.n;
    c.n_out = 3;
    const bool wide = d.inputs.n > 4;
    c.init_D_spherical = wide ? 0.3 : 2.0;  // wide RFs keep either model within the 128-RF export
    c.init_alpha = 10.0;
    c.w_gen = 0.2;
    c.diag_only = wide;  // the 4-input model exercises the full-metric path of the tile step
    REQUIRE(d.model.configure(c) == Status::kOk);
    const AnalyticModel a;
    std::mt19937_64 rng(3);
    std::uniform_real_distribution<float> ang(-0.4f, 0.4f), thr(0.2f, 0.4f), vel(-1.f, 1.f);
    for (int i = 0; i < 3000; ++i) {
      float x[kStateDim] = {}, u[kControlDim] = {}, xd[kStateDim], feat[kMaxLwprInputs];
      for (int k = kRoll; k <= kYaw; ++k) x[k] = ang(rng);
      for (int k = kVx; k <= kVz; ++k) x[k] = vel(rng);
      u[kThrust] = thr(rng);
      a.derivative(x, u, xd);
      lwpr_features(d.inputs, x, u, feat);
      double fin[kMaxLwprInputs];
      for (int k = 0; k < d.inputs.n; ++k) fin[k] = feat[k];
      const double y[3] = {xd[kVx] - 0.1 * x[kVx], xd[kVy], xd[kVz]};
      REQUIRE(d.model.update(std::span<const double>(fin, static_cast<size_t>(d.inputs.n)), y) ==
              Status::kOk);
    }
    MESSAGE(std::string(in) << ": RFs " << d.model.num_rfs(0) << "/" << d.model.num_rfs(1) << "/"
                            << d.model.num_rfs(2));
    const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
    constexpr int W = 32;
    float xt[kStateDim][W], ut[kControlDim][W], xs[W][kStateDim];
    for (int j = 0; j < W; ++j) {
      for (int k = 0; k < kStateDim; ++k) xs[j][k] = xt[k][j] = k < kRoll ? vel(rng) : ang(rng);
      for (int cc = 0; cc < kControlDim; ++cc)
        ut[cc][j] = cc == kThrust ? thr(rng) : 3.f * ang(rng);
      if (j == 5) xs[j][kRoll] = xt[kRoll][j] = 2.5f;  // lane 5 far outside the training data
    }
    for (int step = 0; step < 10; ++step) {
      for (int j = 0; j < W; ++j) {
        const float u[kControlDim] = {ut[0][j], ut[1][j], ut[2][j], ut[3][j]};
        if (r.wide)
          r.model8.step(xs[j], u, 0.02f, nullptr);
        else
          r.model4.step(xs[j], u, 0.02f, nullptr);
      }
      if (r.wide)
        r.model8.step_tile<W>(xt, ut, 0.02f);
      else
        r.model4.step_tile<W>(xt, ut, 0.02f);
    }
    double worst = 0;
    for (int j = 0; j < W; ++j)
      for (int k = 0; k < kStateDim; ++k)
        worst = std::max(worst, std::abs(static_cast<double>(xs[j][k]) - xt[k][j]) /
                                    std::max(1.0, std::abs(static_cast<double>(xs[j][k]))));
    MESSAGE(std::string(in) << ": worst relative difference after 10 steps " << worst);
    // Two exp polynomials and two summation orders: a few float ulps per step.
    CHECK(worst < 1e-5);
  }
}

TEST_CASE("dynamics files round-trip exactly and reject damage") {
  const LwprDynamics d = train_on_analytic(3000);
  const std::string p = (std::filesystem::temp_directory_path() / "pi2rh_dyn_test.model").string();
  LwprDynamics d2 = d;
  d2.inputs = parse_lwpr_inputs("roll,pitch,yaw,thrust");
  save_lwpr_dynamics(p, d2);
  const LwprDynamics back = load_lwpr_dynamics(p);
  CHECK(back.model.same_state(d.model));
  CHECK(format_lwpr_inputs(back.inputs) == "roll,pitch,yaw,thrust");

  std::ifstream in(p, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  auto rejects = [&](const std::string& content, const char* why) {
    const std::string q = p + ".bad";
    std::ofstream(q, std::ios::binary) << content;
    try {
      (void)load_lwpr_dynamics(q);
    } catch (const LwprFileError& e) {
      const std::string msg = std::string(why) + ": " + e.what();
      MESSAGE(msg);
      return true;
    }
    return false;
  };
  CHECK(rejects(bytes.substr(0, bytes.size() - 40), "truncated"));
  std::string flipped = bytes;
  flipped[flipped.size() - 100] ^= 0x5a;
  CHECK(rejects(flipped, "corrupt"));
  const std::string first_line = "pi2rh-lwpr-dynamics " + std::to_string(kLwprDynamicsFileVersion);
  REQUIRE(bytes.rfind(first_line + "\n", 0) == 0);
  std::string newer = bytes;
  newer.replace(0, first_line.size(), "pi2rh-lwpr-dynamics 9");
  CHECK(rejects(newer, "newer version"));
  std::string v1 = bytes;  // version 1 had no crc32 line and no header checksum
  v1.replace(0, first_line.size(), "pi2rh-lwpr-dynamics 1");
  v1.erase(v1.find("crc32 "), 15);
  CHECK(load_error(v1).find("retrain") != std::string::npos);
  CHECK(rejects("hello", "not a model"));
  CHECK_THROWS_AS(parse_lwpr_inputs("roll,speed"), std::invalid_argument);
  CHECK_THROWS_AS(parse_lwpr_inputs("roll,roll"), std::invalid_argument);
  CHECK_THROWS_AS((void)load_lwpr_dynamics("/nonexistent.model"), LwprFileError);
}

TEST_CASE("a dynamics file whose inputs line was reordered is refused by the header checksum") {
  const LwprDynamics d = train_on_analytic(1000);
  const std::string p =
      (std::filesystem::temp_directory_path() / "pi2rh_dyn_reorder.model").string();
  save_lwpr_dynamics(p, d);
  std::string bytes = read_all(p);
  std::filesystem::remove(p);
  REQUIRE(load_error(bytes).empty());
  // Same length, same set of inputs, roll and pitch swapped: the features would be mis-mapped.
  const std::size_t at = bytes.find("inputs roll,pitch,");
  REQUIRE(at != std::string::npos);
  bytes.replace(at, 18, "inputs pitch,roll,");
  const std::string e = load_error(bytes);
  CAPTURE(e);
  CHECK_FALSE(e.empty());
  CHECK(e.find("checksum") != std::string::npos);
  CHECK(e.find("header") != std::string::npos);
}

TEST_CASE("a dynamics file announcing a huge model size is refused before allocating it") {
  const LwprDynamics d = train_on_analytic(1000);
  const std::string p = (std::filesystem::temp_directory_path() / "pi2rh_dyn_huge.model").string();
  save_lwpr_dynamics(p, d);
  std::string bytes = read_all(p);
  std::filesystem::remove(p);
  const std::size_t at = bytes.find("lwpr_bytes ");
  REQUIRE(at != std::string::npos);
  const std::size_t eol = bytes.find('\n', at);
  // 2^30 - 1 bytes announced in a file of a few tens of kilobytes.
  bytes.replace(at, eol - at, "lwpr_bytes 1073741823");
  const test::AllocStats before = test::alloc_stats();
  const std::string e = load_error(bytes);
  const test::AllocStats used = test::alloc_since(before);
  CAPTURE(e);
  CAPTURE(used.bytes);
  CAPTURE(used.largest);
  CHECK_FALSE(e.empty());
  CHECK(used.refused == 0);
  // At most the file's own size a few times over (a buffer of it, strings), never the size the
  // header announces.
  CHECK(used.largest <= 2 * bytes.size() + 4096);
}

}  // namespace
}  // namespace pi2rh
