// The LWPR-learned dynamics model: trained on the analytic model's accelerations it must
// reproduce them where its receptive fields answer; the rate loop and noise plumbing follow their
// closed forms; model files round-trip and reject damage.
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

// World-frame acceleration of the rigid body, in double from the Z-Y-X Euler angles: thrust F along
// body z, a = F/m R e3 - g e3 (R = Rz(psi) Ry(theta) Rx(phi)); what the model was trained on.
void closed_form_acceleration(const float* x, double thrust_n, const QuadParams& p, double a[3]) {
  const double phi = x[kRoll], th = x[kPitch], psi = x[kYaw];
  const double f = thrust_n / p.mass_kg;
  a[0] = f * (std::cos(psi) * std::sin(th) * std::cos(phi) + std::sin(psi) * std::sin(phi));
  a[1] = f * (std::sin(psi) * std::sin(th) * std::cos(phi) - std::cos(psi) * std::sin(phi));
  a[2] = f * std::cos(th) * std::cos(phi) - p.gravity_m_s2;
}

// Weight sum, mean and variance of output o of the model's flat predictor at (x, u).
struct FlatAt {
  float sum_w, mean, var;
};
FlatAt flat_at(const LwprModel4& m, const float* x, const float* u, int o) {
  float in[4], xn[4];
  lwpr_features(m.inputs, x, u, in);
  lwpr_flat_normalize(*m.flat, in, xn);
  FlatAt r{};
  r.sum_w = lwpr_flat_predict_one(*m.flat, o, xn, &r.mean, &r.var);
  return r;
}

TEST_CASE("along a path inside the training box the RFs answer, not the analytic fallback") {
  const LwprDynamics d = train_on_analytic(20000);
  const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
  REQUIRE_FALSE(r.wide);
  const QuadParams params;
  const AnalyticModel a;
  float xa[kStateDim] = {}, xl[kStateDim] = {};
  xa[kPz] = xl[kPz] = 1.0f;
  float min_sum_w = 1e30f;
  double worst_acc = 0.0;
  // 1 s of a gentle manoeuvre inside the training range (|angles| < 0.4 rad, F in [0.2, 0.4] N).
  for (int t = 0; t < 50; ++t) {
    const float u[kControlDim] = {0.8f * std::sin(0.3f * t), 0.6f * std::cos(0.2f * t), 0.1f,
                                  0.30f};
    double truth[3];
    closed_form_acceleration(xl, u[kThrust], params, truth);
    for (int o = 0; o < 3; ++o) {
      const FlatAt f = flat_at(r.model4, xl, u, o);
      min_sum_w = std::min(min_sum_w, f.sum_w);
      worst_acc = std::max(worst_acc, std::abs(f.mean - truth[o]));
    }
    a.step(xa, u, 0.02f, nullptr);
    r.model4.step(xl, u, 0.02f, nullptr);
  }
  CAPTURE(min_sum_w);
  CAPTURE(worst_acc);
  // Every training input had an RF with activation above w_gen = 0.2 when it was seen (else one
  // was added there), so inside the training box the weight sum stays above that; the fallback
  // (analytic prior) answers only where it is 0.
  CHECK(min_sum_w > 0.2f);
  // A learned acceleration within 0.2 m/s^2 of the closed form everywhere on the path bounds the
  // 1-s drift by 0.2 * 1^2 / 2 = 0.1 m.
  CHECK(worst_acc < 0.2);
  for (int i = 0; i < 3; ++i) CHECK(std::abs(xa[kPx + i] - xl[kPx + i]) < 0.1f);
}

TEST_CASE("the LWPR model's rates and roll follow the discrete first-order rate response") {
  // With only a roll-rate command p_des from level attitude, Euler steps of p' = k (p_des - p)
  // give p_n = p_des (1 - a^n), a = 1 - k dt, and phi' = p (q = r = 0, theta = 0) gives
  // phi_n = dt sum_{i<n} p_i = dt p_des (n - (1 - a^n) / (1 - a)); pitch, yaw, q, r stay 0.
  const LwprDynamics d = train_on_analytic(3000);
  const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
  const double k = QuadParams{}.rate_gain_per_s, dt = 0.02, p_des = 0.5;
  float x[kStateDim] = {};
  x[kPz] = 1.0f;
  const float u[kControlDim] = {static_cast<float>(p_des), 0.f, 0.f, 0.30f};
  constexpr int kSteps = 50;
  for (int t = 0; t < kSteps; ++t) r.model4.step(x, u, static_cast<float>(dt), nullptr);
  const double an = std::pow(1.0 - k * dt, kSteps);
  const double p_n = p_des * (1.0 - an);
  const double phi_n = dt * p_des * (kSteps - (1.0 - an) / (k * dt));
  // 50 float steps: a few float ulps of rounding each, relative.
  CHECK(x[kRateP] == doctest::Approx(p_n).epsilon(1e-5));
  CHECK(x[kRoll] == doctest::Approx(phi_n).epsilon(1e-5));
  CHECK(x[kRateQ] == 0.0f);
  CHECK(x[kRateR] == 0.0f);
  CHECK(x[kPitch] == 0.0f);
  CHECK(x[kYaw] == 0.0f);
}

TEST_CASE("sampled noise moves each velocity by exactly dt * sigma * n") {
  // One step with standard normals n and one without: the accelerations differ by sigma * n,
  // sigma the square root of the model's predicted variance at (x, u); one Euler step turns that
  // into a velocity change dt * sigma * n and leaves the positions alone.
  const LwprDynamics d = train_on_analytic(20000);
  const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
  const float n[3] = {0.7f, -1.3f, 2.1f};  // distinct per axis, so a mix-up of axes shows
  for (float roll : {0.1f, 2.5f}) {        // inside the training data, and far outside (fallback)
    CAPTURE(roll);
    float x0[kStateDim] = {};
    x0[kPz] = 1.0f;
    x0[kRoll] = roll;
    x0[kVx] = 0.3f;
    const float u[kControlDim] = {0.2f, -0.1f, 0.f, 0.3f};
    float xn[kStateDim], xm[kStateDim];
    std::copy(x0, x0 + kStateDim, xn);
    std::copy(x0, x0 + kStateDim, xm);
    r.model4.step(xn, u, 0.02f, n);
    r.model4.step(xm, u, 0.02f, nullptr);
    for (int o = 0; o < 3; ++o) {
      const FlatAt f = flat_at(r.model4, x0, u, o);
      const double var = f.sum_w > 0.f ? f.var : LwprModel4::kUnsupportedVariance;
      if (roll > 1.f) CHECK(f.sum_w == 0.0f);  // the fallback's variance is the one used
      const double expected = 0.02 * std::sqrt(var) * n[o];
      const double got = static_cast<double>(xn[kVx + o]) - static_cast<double>(xm[kVx + o]);
      CAPTURE(o);
      CAPTURE(expected);
      CAPTURE(got);
      CHECK(expected != 0.0);
      // Float rounding of the two velocities (an ulp of each) and of the product (a few 1e-7).
      const double ulp = 1.2e-7 * std::max(std::abs(xn[kVx + o]), std::abs(xm[kVx + o]));
      CHECK(std::abs(got - expected) <= 2.0 * ulp + 1e-6 * std::abs(expected));
    }
    for (int i = kPx; i <= kPz; ++i) CHECK(xn[i] == xm[i]);
  }
}

TEST_CASE("sigma^2: the mixture variance is Lwpr::predict's Eq. 1 variance, the bound squared its "
          "conf^2, which grows away from the data; the tile form gives the same values") {
  const LwprDynamics d = train_on_analytic(20000);
  const LwprRolloutModel r = make_lwpr_rollout_model(d, QuadParams{});
  const AnalyticModel a;
  bool thin_seen = false;
  int supported = 0;
  // Along a ray in roll from inside the training box (|roll| <= 0.4) out of it.
  for (int step = 0; step <= 40; ++step) {
    float x[kStateDim] = {}, xd[kStateDim];
    x[kRoll] = 0.05f + 0.02f * static_cast<float>(step);
    x[kPitch] = -0.1f;
    x[kYaw] = 0.05f;
    const float u[kControlDim] = {0.f, 0.f, 0.f, 0.3f};
    a.derivative(x, u, xd);
    const float prior[3] = {xd[kVx], xd[kVy], xd[kVz]};
    LwprModel4 mix = r.model4, conf = r.model4;
    mix.variance = LwprVariance::kMixture;
    conf.variance = LwprVariance::kConfidence;
    float mean_m[3], var_m[3], mean_c[3], var_c[3];
    mix.acceleration(x, u, prior, mean_m, var_m);
    conf.acceleration(x, u, prior, mean_c, var_c);
    const double in[4] = {x[kRoll], x[kPitch], x[kYaw], u[kThrust]};
    LwprPrediction pred[3];
    REQUIRE(d.model.predict(in, pred) == Status::kOk);
    for (int o = 0; o < 3; ++o) {
      CAPTURE(step);
      CAPTURE(o);
      CHECK(mean_m[o] == mean_c[o]);
      if (pred[o].sum_w == 0.0) {  // no support: the analytic prior with the fixed variance
        CHECK(mean_m[o] == prior[o]);
        CHECK(var_m[o] == kLwprUnsupportedVariance);
        CHECK(var_c[o] == kLwprUnsupportedVariance);
        continue;
      }
      ++supported;
      // Float against double, one pass about the prior against two passes: relative 1e-4 (the
      // sums' float rounding over ~20 fields), absolute 1e-7 for spreads that nearly cancel.
      CHECK(var_m[o] == doctest::Approx(pred[o].variance).epsilon(1e-4).scale(1e-3));
      const double conf2 = std::min(pred[o].conf * pred[o].conf,
                                    static_cast<double>(kLwprUnsupportedVariance));
      CHECK(var_c[o] == doctest::Approx(conf2).epsilon(1e-4).scale(1e-3));
      if (pred[o].sum_w < 0.3 && conf2 < kLwprUnsupportedVariance) {
        thin_seen = true;
        CHECK(var_c[o] > 3.0 * var_m[o]);  // conf^2 = mixture / sum w
      }
    }
    // The tile form, lane 0 of a 4-lane tile, gives the same bits.
    float xt[kStateDim][4], ut[kControlDim][4], xdot[kStateDim][4], vt[3][4];
    for (int i = 0; i < kStateDim; ++i)
      for (int j = 0; j < 4; ++j) xt[i][j] = x[i];
    for (int c = 0; c < kControlDim; ++c)
      for (int j = 0; j < 4; ++j) ut[c][j] = u[c];
    conf.accel_tile<4>(xt, ut, xdot, vt);
    for (int o = 0; o < 3; ++o) {
      CHECK(xdot[kVx + o][0] == mean_c[o]);
      CHECK(vt[o][3] == var_c[o]);
    }
  }
  CHECK(supported > 30);
  CHECK(thin_seen);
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
    // Both evaluate the receptive fields with the same expressions in the same order
    // (models/lwpr_accel.h): the same bits.
    CHECK(worst == 0.0);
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
