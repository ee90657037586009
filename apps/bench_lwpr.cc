#include "apps/bench_lwpr.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <memory>
#include <numeric>
#include <sstream>
#include <vector>

#include "learning/lwpr.h"
#include "learning/lwpr_flat.h"
#include "learning/lwpr_flat_export.h"

namespace pi2rh {

namespace {

// xoshiro256** seeded with splitmix64: the same stream on every platform.
class Rng {
 public:
  explicit Rng(std::uint64_t seed) {
    for (auto& s : s_) {
      seed += 0x9E3779B97F4A7C15ull;
      std::uint64_t z = seed;
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
      s = z ^ (z >> 31);
    }
  }
  std::uint64_t next() {
    const std::uint64_t r = rotl(s_[1] * 5, 7) * 9;
    const std::uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = rotl(s_[3], 45);
    return r;
  }
  double uniform() { return static_cast<double>(next() >> 11) * 0x1.0p-53; }  // [0, 1)
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  double normal() {  // Box-Muller
    const double u1 = 1.0 - uniform();
    const double u2 = uniform();
    return std::sqrt(-2.0 * std::log(u1)) * std::cos(6.283185307179586 * u2);
  }
  int below(int n) { return static_cast<int>(uniform() * n); }

 private:
  static std::uint64_t rotl(std::uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  std::array<std::uint64_t, 4> s_{};
};

void shuffle(std::vector<int>& v, Rng& rng) {
  for (int i = static_cast<int>(v.size()) - 1; i > 0; --i) {
    std::swap(v[static_cast<std::size_t>(i)], v[static_cast<std::size_t>(rng.below(i + 1))]);
  }
}

Lwpr make_model(const LwprConfig& cfg) {
  Lwpr m;
  std::string err;
  if (m.configure(cfg, &err) != Status::kOk)
    throw std::logic_error("LWPR benchmark config: " + err);
  return m;
}

void must(Status s) {
  if (s != Status::kOk)
    throw std::logic_error("LWPR benchmark: unexpected status " + std::string(to_string(s)));
}

double grid_nmse(const Lwpr& m) {
  std::vector<double> truth, pred;
  for (int i = 0; i <= 40; ++i) {
    for (int j = 0; j <= 40; ++j) {
      const double x[2] = {-1.0 + 0.05 * i, -1.0 + 0.05 * j};
      double y = 0.0;
      must(m.predict_mean(x, std::span<double>(&y, 1)));
      truth.push_back(lwpr_cross_function(x[0], x[1]));
      pred.push_back(y);
    }
  }
  const double mean =
      std::accumulate(truth.begin(), truth.end(), 0.0) / static_cast<double>(truth.size());
  double var = 0.0, mse = 0.0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    var += (truth[i] - mean) * (truth[i] - mean);
    mse += (truth[i] - pred[i]) * (truth[i] - pred[i]);
  }
  return mse / var;  // both sums over the same count
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::string json_num(double v) {
  if (!std::isfinite(v)) return "null";
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

bool write_file(const std::string& path, const std::string& text) {
  if (path.empty()) return true;
  std::ofstream f(path, std::ios::trunc);
  f << text;
  f.flush();
  return static_cast<bool>(f);
}

LwprConfig cross_fresh_config() {
  LwprConfig c;
  c.n_in = 2;
  c.n_out = 1;
  c.init_D_spherical = 50.0;
  c.init_alpha = 250.0;
  c.w_gen = 0.2;
  return c;
}

Lwpr train_cross_fresh(std::uint64_t seed, int n_samples, std::ostream* progress, double* seconds,
                       LwprPruneSetting prune = {}) {
  LwprConfig cfg = cross_fresh_config();
  cfg.w_prune = prune.w_prune;
  cfg.prune_rule = prune.rule;
  Lwpr m = make_model(cfg);
  Rng rng(seed);
  const auto t0 = std::chrono::steady_clock::now();
  double sse = 0.0;
  for (int k = 1; k <= n_samples; ++k) {
    const double x[2] = {rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)};
    const double y = lwpr_cross_function(x[0], x[1]) + rng.uniform(-0.05, 0.05);
    double yp = 0.0;
    must(m.update(x, std::span<const double>(&y, 1), std::span<double>(&yp, 1)));
    sse += (y - yp) * (y - yp);
    if (progress && k % 1000 == 0) {
      *progress << "  cross (a) #data " << std::setw(6) << k << "  #RFs " << std::setw(3)
                << m.num_rfs(0) << "  train MSE " << std::setprecision(4) << sse / 1000.0 << '\n';
      sse = 0.0;
    }
  }
  if (seconds) *seconds = seconds_since(t0);
  return m;
}

// Quadrotor-like training data: inputs roll, pitch, yaw (rad) and collective thrust (N); outputs
// the world-frame accelerations of a 33 g vehicle (Z-Y-X Euler angles, z up).
struct QuadSample {
  double x[4];
  double y[3];
};
QuadSample quad_sample(Rng& rng) {
  constexpr double kMassKg = 0.033, kG = 9.81;  // Crazyflie 2.1 take-off mass, standard gravity
  QuadSample s{};
  const double phi = rng.uniform(-0.5, 0.5), theta = rng.uniform(-0.5, 0.5),
               psi = rng.uniform(-0.5, 0.5);
  const double f = rng.uniform(0.15, 0.55);
  s.x[0] = phi;
  s.x[1] = theta;
  s.x[2] = psi;
  s.x[3] = f;
  const double a = f / kMassKg;
  s.y[0] = a * (std::cos(phi) * std::sin(theta) * std::cos(psi) + std::sin(phi) * std::sin(psi)) +
           0.05 * rng.normal();
  s.y[1] = a * (std::cos(phi) * std::sin(theta) * std::sin(psi) - std::sin(phi) * std::cos(psi)) +
           0.05 * rng.normal();
  s.y[2] = a * std::cos(phi) * std::cos(theta) - kG + 0.05 * rng.normal();
  return s;
}

LwprConfig quad_config() {
  LwprConfig c;
  c.n_in = 4;
  c.n_out = 3;
  c.norm_in = {0.5, 0.5, 0.5, 0.2};
  // Wide RFs and a strong smoothness penalty keep about 20 RFs per output, the paper's scale.
  c.init_D_spherical = 1.0;
  c.penalty = 0.02;
  c.w_gen = 0.1;
  return c;
}

double hetero_1d_function(double x) {
  return 10.0 * std::sin(7.8 * std::log(1.0 + x)) / (1.0 + 0.1 * x * x) + 5.0;
}

}  // namespace

double lwpr_cross_function(double x1, double x2) {
  return std::max({std::exp(-10.0 * x1 * x1), std::exp(-50.0 * x2 * x2),
                   1.25 * std::exp(-5.0 * (x1 * x1 + x2 * x2))});
}

namespace {

// (b)'s 500 points, drawn from rng (which then goes on to shuffle the epochs).
LwprTrainingSet cross_epochs_data(Rng& rng) {
  LwprTrainingSet d;
  for (int i = 0; i < 500; ++i) {
    const double x1 = rng.uniform(-1.0, 1.0), x2 = rng.uniform(-1.0, 1.0);
    d.x.push_back({x1, x2});
    d.y.push_back(lwpr_cross_function(x1, x2) + 0.1 * rng.normal());
  }
  return d;
}

// (c)'s 500 points (x in x[i][0]).
LwprTrainingSet hetero_1d_data(Rng& rng) {
  LwprTrainingSet d;
  for (int i = 0; i < 500; ++i) {
    const double x = rng.uniform(0.0, 10.0);
    d.x.push_back({x, 0.0});
    d.y.push_back(hetero_1d_function(x) + 0.1 * rng.normal() * x);
  }
  return d;
}

}  // namespace

LwprCrossResult lwpr_cross_fresh(std::uint64_t seed, int n_samples, std::ostream* progress,
                                 LwprPruneSetting prune) {
  LwprCrossResult r;
  const Lwpr m = train_cross_fresh(seed, n_samples, progress, &r.train_seconds, prune);
  r.nmse = grid_nmse(m);
  r.n_rf = m.num_rfs(0);
  r.n_data = m.n_data();
  r.n_pruned = m.n_pruned(0);
  return r;
}

LwprTrainingSet lwpr_cross_epochs_data(std::uint64_t seed) {
  Rng rng(seed);
  return cross_epochs_data(rng);
}

LwprTrainingSet lwpr_hetero_1d_data(std::uint64_t seed) {
  Rng rng(seed);
  return hetero_1d_data(rng);
}

LwprCrossResult lwpr_cross_epochs(std::uint64_t seed, int n_epochs, std::ostream* progress,
                                  LwprPruneSetting prune) {
  LwprConfig c;
  c.n_in = 2;
  c.n_out = 1;
  c.init_D_spherical = 25.0;
  c.init_alpha = 250.0;
  c.w_gen = 0.2;
  c.diag_only = false;
  c.meta = true;
  c.meta_rate = 250.0;
  c.w_prune = prune.w_prune;
  c.prune_rule = prune.rule;
  Lwpr m = make_model(c);
  Rng rng(seed);
  constexpr int kN = 500;
  const LwprTrainingSet data = cross_epochs_data(rng);
  const std::vector<std::array<double, 2>>& xs = data.x;
  const std::vector<double>& ys = data.y;
  const double ymean = std::accumulate(ys.begin(), ys.end(), 0.0) / kN;
  double yvar = 0.0;
  for (double y : ys) yvar += (y - ymean) * (y - ymean) / kN;
  std::vector<int> order(kN);
  std::iota(order.begin(), order.end(), 0);
  LwprCrossResult r;
  const auto t0 = std::chrono::steady_clock::now();
  for (int e = 0; e < n_epochs; ++e) {
    shuffle(order, rng);
    double sse = 0.0;
    for (int i : order) {
      double yp = 0.0;
      must(m.update(xs[static_cast<std::size_t>(i)],
                    std::span<const double>(&ys[static_cast<std::size_t>(i)], 1),
                    std::span<double>(&yp, 1)));
      sse += (ys[static_cast<std::size_t>(i)] - yp) * (ys[static_cast<std::size_t>(i)] - yp);
    }
    if (progress) {
      *progress << "  cross (b) epoch " << std::setw(2) << e + 1 << "  #data " << std::setw(6)
                << m.n_data() << "  #RFs " << std::setw(3) << m.num_rfs(0) << "  train nMSE "
                << std::setprecision(4) << sse / kN / yvar << '\n';
    }
  }
  r.train_seconds = seconds_since(t0);
  r.nmse = grid_nmse(m);
  r.n_rf = m.num_rfs(0);
  r.n_data = m.n_data();
  r.n_pruned = m.n_pruned(0);
  return r;
}

LwprHeteroResult lwpr_hetero_1d(std::uint64_t seed, int n_epochs, std::ostream* progress) {
  const auto f = hetero_1d_function;
  LwprConfig c;
  c.n_in = 1;
  c.n_out = 1;
  c.init_D_spherical = 20.0;
  c.init_alpha = 40.0;
  c.penalty = 1e-4;
  c.diag_only = true;
  Lwpr m = make_model(c);
  Rng rng(seed);
  constexpr int kN = 500;
  const LwprTrainingSet data = hetero_1d_data(rng);
  std::vector<double> xs(kN), ys(kN);
  for (int i = 0; i < kN; ++i) {
    xs[static_cast<std::size_t>(i)] = data.x[static_cast<std::size_t>(i)][0];
    ys[static_cast<std::size_t>(i)] = data.y[static_cast<std::size_t>(i)];
  }
  std::vector<int> order(kN);
  std::iota(order.begin(), order.end(), 0);
  for (int e = 0; e < n_epochs; ++e) {
    shuffle(order, rng);
    for (int i : order) {
      must(m.update(std::span<const double>(&xs[static_cast<std::size_t>(i)], 1),
                    std::span<const double>(&ys[static_cast<std::size_t>(i)], 1)));
    }
    if (progress && (e + 1) % 5 == 0) {
      *progress << "  1-D (c) epoch " << std::setw(2) << e + 1 << "  #RFs " << m.num_rfs(0) << '\n';
    }
  }
  LwprHeteroResult r;
  struct Acc {
    double sum = 0.0;
    int n = 0;
    void add(double v) {
      sum += v;
      ++n;
    }
    double mean() const { return n > 0 ? sum / n : 0.0; }
  };
  Acc lo, hi, rlo, rhi, vlo, vhi;
  double sse = 0.0, sum_t = 0.0, sum_tt = 0.0;
  double sse_r = 0.0, sum_t_r = 0.0, sum_tt_r = 0.0;
  int n_r = 0;
  constexpr int kTest = 500;
  for (int k = 0; k < kTest; ++k) {
    const double x = 10.0 * k / (kTest - 1);
    LwprPrediction p;
    must(m.predict(std::span<const double>(&x, 1), std::span<LwprPrediction>(&p, 1)));
    const double conf = std::min(p.conf, 1e6);  // a point without support must not swamp the mean
    const double var = std::min(p.variance, 1e6);
    (x < 5.0 ? lo : hi).add(conf);
    if (x >= 2.0) {
      (x < 6.0 ? rlo : rhi).add(conf);
      (x < 6.0 ? vlo : vhi).add(var);
    }
    const double t = f(x);
    sse += (t - p.mean) * (t - p.mean);
    sum_t += t;
    sum_tt += t * t;
    if (x >= 2.0) {
      sse_r += (t - p.mean) * (t - p.mean);
      sum_t_r += t;
      sum_tt_r += t * t;
      ++n_r;
    }
  }
  r.conf_low = lo.mean();
  r.conf_high = hi.mean();
  r.conf_resolved_low = rlo.mean();
  r.conf_resolved_high = rhi.mean();
  r.var_resolved_low = vlo.mean();
  r.var_resolved_high = vhi.mean();
  const double var = sum_tt / kTest - (sum_t / kTest) * (sum_t / kTest);
  r.nmse = sse / kTest / var;
  const double var_r = sum_tt_r / n_r - (sum_t_r / n_r) * (sum_t_r / n_r);
  r.nmse_resolved = sse_r / n_r / var_r;
  r.n_rf = m.num_rfs(0);
  return r;
}

LwprNoiseResult lwpr_hetero_noise(std::uint64_t seed, int n_samples) {
  LwprConfig c;
  c.init_D_spherical = 20.0;
  c.init_alpha = 40.0;
  c.update_D = false;
  Lwpr m = make_model(c);
  Rng rng(seed);
  for (int i = 0; i < n_samples; ++i) {
    const double x = rng.uniform(0.0, 10.0);
    const double y = 1.0 + 0.5 * x + 0.1 * x * rng.normal();
    must(m.update(std::span<const double>(&x, 1), std::span<const double>(&y, 1)));
  }
  double lo = 0.0, hi = 0.0;
  int n_lo = 0, n_hi = 0;
  constexpr int kTest = 1001;
  for (int k = 0; k < kTest; ++k) {
    const double x = 10.0 * k / (kTest - 1);
    if (x < 2.0) continue;
    LwprPrediction p;
    must(m.predict(std::span<const double>(&x, 1), std::span<LwprPrediction>(&p, 1)));
    if (x < 6.0) {
      lo += p.variance;
      ++n_lo;
    } else {
      hi += p.variance;
      ++n_hi;
    }
  }
  LwprNoiseResult r;
  r.var_low = lo / n_lo;
  r.var_high = hi / n_hi;
  r.n_rf = m.num_rfs(0);
  return r;
}

int run_lwpr_cross_benchmark(std::ostream& out, const std::string& json_path, std::uint64_t seed) {
  constexpr double kTargetNmse = 0.03;  // brief target for the reference example (a)
  constexpr int kTargetRfs = 60;
  std::cerr << "LWPR cross benchmark, seed " << seed << '\n';
  const LwprCrossResult a = lwpr_cross_fresh(seed, 20000, &std::cerr);
  const LwprCrossResult b = lwpr_cross_epochs(seed, 20, &std::cerr);
  const LwprHeteroResult c = lwpr_hetero_1d(seed, 20, &std::cerr);
  const LwprNoiseResult cn = lwpr_hetero_noise(seed, 20000);
  // (d) the two pruning rules (lwpr.md §3 step 4) on (a) and (b) with w_prune 0.5; at the default
  // w_prune = 1 pruning never fires and the rows above hold for either rule.
  struct PruneRow {
    const char* name;
    LwprCrossResult r;
  };
  constexpr double kPruneW = 0.5;
  const PruneRow d[4] = {
      {"  (a) w_prune 0.5, narrower removed",
       lwpr_cross_fresh(seed, 20000, nullptr, {kPruneW, LwprPruneRule::kNarrower})},
      {"  (a) w_prune 0.5, wider removed (C)",
       lwpr_cross_fresh(seed, 20000, nullptr, {kPruneW, LwprPruneRule::kWider})},
      {"  (b) w_prune 0.5, narrower removed",
       lwpr_cross_epochs(seed, 20, nullptr, {kPruneW, LwprPruneRule::kNarrower})},
      {"  (b) w_prune 0.5, wider removed (C)",
       lwpr_cross_epochs(seed, 20, nullptr, {kPruneW, LwprPruneRule::kWider})},
  };
  const bool pass_a = a.nmse <= kTargetNmse && a.n_rf <= kTargetRfs;
  const bool pass_c = c.band_widens();

  std::ostringstream t;
  t << std::fixed;
  t << "LWPR cross function, seed " << seed << " (nMSE on the noise-free 41x41 grid)\n";
  t << "variant                                   #data   #RFs    nMSE    train_s  target\n";
  auto row = [&t](const char* name, const LwprCrossResult& r, const std::string& target) {
    t << std::left << std::setw(40) << name << std::right << std::setw(7) << r.n_data
      << std::setw(7) << r.n_rf << std::setprecision(4) << std::setw(9) << r.nmse
      << std::setprecision(2) << std::setw(10) << r.train_seconds << "  " << target << '\n';
  };
  row("(a) 20x1000 fresh, uniform noise 0.05", a,
      std::string("nMSE<=0.03, RFs<=60: ") + (pass_a ? "PASS" : "FAIL"));
  row("(b) 500 pts x 20 epochs, full D, meta", b, "(reported)");
  t << "(c) 1-D heteroscedastic, 500 pts x 20 epochs: #RFs " << c.n_rf << ", nMSE "
    << std::setprecision(4) << c.nmse << '\n';
  t << "    mean conf   x in [0,5): " << c.conf_low << "   [5,10]: " << c.conf_high
    << "   (x<2 is under-resolved, see bench_lwpr.h)\n";
  t << "    mean conf   x in [2,6): " << c.conf_resolved_low
    << "   [6,10]: " << c.conf_resolved_high << '\n';
  t << "    mean var    x in [2,6): " << c.var_resolved_low << "   [6,10]: " << c.var_resolved_high
    << "   band widens: " << (pass_c ? "PASS" : "FAIL") << '\n';
  // Closed form of the generating noise: mean of (0.1 x)^2 over [a, b) = 0.01 (b^3 - a^3) / 3(b -
  // a).
  t << "(c') linear mean, noise 0.1 x, 20000 fresh samples, fixed metric: #RFs " << cn.n_rf << '\n';
  t << "    mean var    x in [2,6): " << cn.var_low << "   [6,10]: " << cn.var_high << "   ratio "
    << cn.var_high / cn.var_low << "   (noise: 0.1733, 0.6533, ratio 3.769)\n";
  t << "(d) pruning rules (default: "
    << (LwprConfig{}.prune_rule == LwprPruneRule::kWider ? "wider" : "narrower") << " removed)\n";
  for (const PruneRow& p : d) {
    row(p.name, p.r, "pruned " + std::to_string(p.r.n_pruned));
  }
  out << t.str();

  std::ostringstream j;
  j << "{\n  \"benchmark\": \"lwpr_cross\",\n  \"seed\": " << seed << ",\n";
  j << "  \"a_fresh\": {\"n_data\": " << a.n_data << ", \"n_rf\": " << a.n_rf
    << ", \"nmse\": " << json_num(a.nmse) << ", \"train_s\": " << json_num(a.train_seconds)
    << ", \"target_nmse\": " << kTargetNmse << ", \"target_rf\": " << kTargetRfs
    << ", \"pass\": " << (pass_a ? "true" : "false") << "},\n";
  j << "  \"b_epochs\": {\"n_data\": " << b.n_data << ", \"n_rf\": " << b.n_rf
    << ", \"nmse\": " << json_num(b.nmse) << ", \"train_s\": " << json_num(b.train_seconds)
    << "},\n";
  j << "  \"c_hetero_1d\": {\"n_rf\": " << c.n_rf << ", \"nmse\": " << json_num(c.nmse)
    << ", \"conf_low\": " << json_num(c.conf_low) << ", \"conf_high\": " << json_num(c.conf_high)
    << ", \"conf_resolved_low\": " << json_num(c.conf_resolved_low)
    << ", \"conf_resolved_high\": " << json_num(c.conf_resolved_high)
    << ", \"var_resolved_low\": " << json_num(c.var_resolved_low)
    << ", \"var_resolved_high\": " << json_num(c.var_resolved_high)
    << ", \"pass\": " << (pass_c ? "true" : "false") << "},\n";
  j << "  \"c_noise_recovery\": {\"n_rf\": " << cn.n_rf << ", \"var_low\": " << json_num(cn.var_low)
    << ", \"var_high\": " << json_num(cn.var_high) << "},\n";
  j << "  \"d_prune_rules\": [";
  for (int i = 0; i < 4; ++i) {
    j << (i ? ", " : "") << "{\"name\": \"" << d[i].name << "\", \"w_prune\": " << kPruneW
      << ", \"n_rf\": " << d[i].r.n_rf << ", \"n_pruned\": " << d[i].r.n_pruned
      << ", \"nmse\": " << json_num(d[i].r.nmse) << "}";
  }
  j << "],\n";
  j << "  \"pass\": " << (pass_a && pass_c ? "true" : "false") << "\n}\n";
  if (!write_file(json_path, j.str())) {
    std::cerr << "cannot write " << json_path << '\n';
    return 2;
  }
  return pass_a && pass_c ? 0 : 1;
}

// ---------------------------------------------------------------------------------------------
// Speed

namespace {

volatile double g_sink_d = 0.0;
volatile float g_sink_f = 0.0f;

// Median over batches of the time per call, in nanoseconds.
template <class F>
double median_ns(F&& call, int calls_per_batch, int batches) {
  using Clock = std::chrono::steady_clock;
  for (int i = 0; i < calls_per_batch; ++i) call(i);  // warm-up
  std::vector<double> per_call;
  per_call.reserve(static_cast<std::size_t>(batches));
  int k = 0;
  for (int b = 0; b < batches; ++b) {
    const auto t0 = Clock::now();
    for (int i = 0; i < calls_per_batch; ++i) call(k++);
    per_call.push_back(std::chrono::duration<double, std::nano>(Clock::now() - t0).count() /
                       calls_per_batch);
  }
  std::nth_element(per_call.begin(), per_call.begin() + batches / 2, per_call.end());
  return per_call[static_cast<std::size_t>(batches / 2)];
}

struct SpeedRow {
  std::string name;
  int n_in = 0, n_out = 0, n_rf = 0;
  double update_ns = 0, predict_ns = 0, predict_mean_ns = 0, flat_mean_ns = 0, flat_var_ns = 0;
};

template <int I, int O, int R>
bool time_model(const Lwpr& trained, const std::vector<std::vector<double>>& upd_x,
                const std::vector<std::vector<double>>& upd_y,
                const std::vector<std::vector<double>>& query, SpeedRow& row) {
  row.n_in = trained.n_in();
  row.n_out = trained.n_out();
  row.n_rf = trained.num_rfs_total();
  const int nq = static_cast<int>(query.size());
  std::vector<LwprPrediction> pred(static_cast<std::size_t>(trained.n_out()));
  std::vector<double> ym(static_cast<std::size_t>(trained.n_out()));
  row.predict_ns = median_ns(
      [&](int i) {
        must(trained.predict(query[static_cast<std::size_t>(i % nq)], pred));
        g_sink_d = g_sink_d + pred[0].mean;
      },
      1000, 201);
  row.predict_mean_ns = median_ns(
      [&](int i) {
        must(trained.predict_mean(query[static_cast<std::size_t>(i % nq)], ym));
        g_sink_d = g_sink_d + ym[0];
      },
      1000, 201);
  auto flat = std::make_unique<LwprFlat<I, O, R>>();
  std::string err;
  if (export_lwpr_flat(trained, *flat, &err) != Status::kOk) {
    std::cerr << "flat export failed: " << err << '\n';
    return false;
  }
  std::vector<std::array<float, I>> qf(static_cast<std::size_t>(nq));
  for (int i = 0; i < nq; ++i) {
    for (int j = 0; j < trained.n_in(); ++j) {
      qf[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)] =
          static_cast<float>(query[static_cast<std::size_t>(i)][static_cast<std::size_t>(j)]);
    }
  }
  float mean[O], var[O];
  row.flat_mean_ns = median_ns(
      [&](int i) {
        lwpr_flat_predict(*flat, qf[static_cast<std::size_t>(i % nq)].data(), mean, nullptr);
        g_sink_f = g_sink_f + mean[0];
      },
      1000, 201);
  row.flat_var_ns = median_ns(
      [&](int i) {
        lwpr_flat_predict(*flat, qf[static_cast<std::size_t>(i % nq)].data(), mean, var);
        g_sink_f = g_sink_f + mean[0] + var[0];
      },
      1000, 201);
  // Updates continue training a copy on fresh samples (the model stays near its trained state).
  Lwpr m = trained;
  const int nu = static_cast<int>(upd_x.size());
  row.update_ns = median_ns(
      [&](int i) {
        const std::size_t k = static_cast<std::size_t>(i % nu);
        must(m.update(upd_x[k], upd_y[k]));
      },
      100, 101);
  return true;
}

}  // namespace

int run_lwpr_speed_bench(std::ostream& out, const std::string& json_path) {
  constexpr double kTargetPredictNs = 300.0;  // brief targets on the 2-core AMD EPYC dev machine
  constexpr double kTargetUpdateNs = 3000.0;
  std::vector<SpeedRow> rows;
  bool ok = true;
  {
    std::cerr << "speed: training the cross model (a)\n";
    const Lwpr m = train_cross_fresh(1, 20000, nullptr, nullptr);
    Rng rng(2);
    std::vector<std::vector<double>> ux, uy, q;
    for (int i = 0; i < 20000; ++i) {
      const double x1 = rng.uniform(-1.0, 1.0), x2 = rng.uniform(-1.0, 1.0);
      ux.push_back({x1, x2});
      uy.push_back({lwpr_cross_function(x1, x2) + rng.uniform(-0.05, 0.05)});
    }
    for (int i = 0; i < 4096; ++i) q.push_back({rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)});
    SpeedRow r;
    r.name = "cross 2-D (a)";
    ok = time_model<2, 1, 64>(m, ux, uy, q, r) && ok;
    rows.push_back(r);
  }
  {
    std::cerr << "speed: training the quadrotor-like model\n";
    Lwpr m = make_model(quad_config());
    Rng rng(3);
    for (int i = 0; i < 20000; ++i) {
      const QuadSample s = quad_sample(rng);
      must(m.update(s.x, s.y));
    }
    std::vector<std::vector<double>> ux, uy, q;
    for (int i = 0; i < 20000; ++i) {
      const QuadSample s = quad_sample(rng);
      ux.emplace_back(s.x, s.x + 4);
      uy.emplace_back(s.y, s.y + 3);
    }
    for (int i = 0; i < 4096; ++i) {
      const QuadSample s = quad_sample(rng);
      q.emplace_back(s.x, s.x + 4);
    }
    SpeedRow r;
    r.name = "quad-like 4-D x 3 out";
    ok = time_model<4, 3, 64>(m, ux, uy, q, r) && ok;
    rows.push_back(r);
  }

  std::ostringstream t;
  t << std::fixed << std::setprecision(3);
  t << "LWPR speed: median time per call in microseconds, a call covers all outputs\n";
  t << "model                  n_in n_out  RFs    update  predict  pred_mean  flat_mean  "
       "flat_var\n";
  auto line = [&t](const std::string& name, const SpeedRow& r, double div, bool head) {
    t << std::left << std::setw(22) << name << std::right;
    if (head) {
      t << std::setw(5) << r.n_in << std::setw(6) << r.n_out << std::setw(5) << r.n_rf;
    } else {
      t << std::setw(16) << "";
    }
    t << std::setw(10) << r.update_ns / div / 1e3 << std::setw(9) << r.predict_ns / div / 1e3
      << std::setw(11) << r.predict_mean_ns / div / 1e3 << std::setw(11)
      << r.flat_mean_ns / div / 1e3 << std::setw(10) << r.flat_var_ns / div / 1e3 << '\n';
  };
  for (const SpeedRow& r : rows) {
    line(r.name, r, 1.0, true);
    if (r.n_out > 1) line("  per output", r, r.n_out, false);
  }
  t << "targets: prediction <= " << kTargetPredictNs / 1e3
    << " us, update <= " << kTargetUpdateNs / 1e3 << " us\n";
  out << t.str();

  std::ostringstream j;
  j << "{\n  \"benchmark\": \"lwpr_speed\",\n  \"unit\": \"ns_per_call_median\",\n  "
       "\"target_predict_ns\": "
    << kTargetPredictNs << ",\n  \"target_update_ns\": " << kTargetUpdateNs
    << ",\n  \"models\": [\n";
  for (std::size_t i = 0; i < rows.size(); ++i) {
    const SpeedRow& r = rows[i];
    j << "    {\"name\": \"" << r.name << "\", \"n_in\": " << r.n_in << ", \"n_out\": " << r.n_out
      << ", \"n_rf\": " << r.n_rf << ", \"update\": " << json_num(r.update_ns)
      << ", \"predict\": " << json_num(r.predict_ns)
      << ", \"predict_mean\": " << json_num(r.predict_mean_ns)
      << ", \"flat_mean\": " << json_num(r.flat_mean_ns)
      << ", \"flat_var\": " << json_num(r.flat_var_ns) << "}"
      << (i + 1 < rows.size() ? ",\n" : "\n");
  }
  j << "  ]\n}\n";
  if (!write_file(json_path, j.str())) {
    std::cerr << "cannot write " << json_path << '\n';
    return 2;
  }
  return ok ? 0 : 2;
}

}  // namespace pi2rh
