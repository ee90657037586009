#include "apps/train.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <map>
#include <numeric>
#include <ostream>
#include <random>
#include <span>
#include <sstream>
#include <stdexcept>

#include <CLI/CLI.hpp>

#include "apps/cli.h"
#include "apps/config_io.h"
#include "apps/spawn.h"

namespace pi2rh {
namespace {

constexpr double kLogDt = 0.02;  // the lockstep log's control-step interval

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> r;
  std::stringstream ss(line);
  std::string item;
  while (std::getline(ss, item, ',')) r.push_back(item);
  return r;
}

LoggedFlight read_one(const std::string& path) {
  std::ifstream f(path);
  if (!f) throw ConfigError(path + ": cannot open");
  std::string line;
  if (!std::getline(f, line)) throw ConfigError(path + ": empty file");
  const std::vector<std::string> header = split(line);
  std::map<std::string, size_t> col;
  for (size_t i = 0; i < header.size(); ++i) col[header[i]] = i;
  static const char* kNames[kStateDim] = {"px",   "py",    "pz",  "vx", "vy", "vz",
                                          "roll", "pitch", "yaw", "p",  "q",  "r"};
  static const char* kCmd[kControlDim] = {"cmd_p", "cmd_q", "cmd_r", "cmd_thrust_n"};
  auto need = [&](const std::string& n) {
    auto it = col.find(n);
    if (it == col.end()) throw ConfigError(path + ": missing column '" + n + "'");
    return it->second;
  };
  const size_t ct = need("t_s");
  size_t ctrue[kStateDim], cest[kStateDim], ccmd[kControlDim];
  for (int i = 0; i < kStateDim; ++i) {
    ctrue[i] = need(std::string("true_") + kNames[i]);
    cest[i] = need(std::string("est_") + kNames[i]);
  }
  for (int c = 0; c < kControlDim; ++c) ccmd[c] = need(kCmd[c]);
  LoggedFlight fl;
  fl.name = path;
  long lineno = 1;
  while (std::getline(f, line)) {
    ++lineno;
    const std::vector<std::string> v = split(line);
    if (v.size() != header.size())
      throw ConfigError(path + ":" + std::to_string(lineno) + ": expected " +
                        std::to_string(header.size()) + " fields");
    auto num = [&](size_t i) {
      char* end = nullptr;
      const double d = std::strtod(v[i].c_str(), &end);
      if (end == v[i].c_str())
        throw ConfigError(path + ":" + std::to_string(lineno) + ": not a number in column '" +
                          header[i] + "'");
      return d;
    };
    State tr, es;
    Control u;
    for (int i = 0; i < kStateDim; ++i) {
      tr[i] = num(ctrue[i]);
      es[i] = num(cest[i]);
    }
    for (int c = 0; c < kControlDim; ++c) u[c] = static_cast<float>(num(ccmd[c]));
    fl.t_s.push_back(num(ct));
    fl.truth.push_back(tr);
    fl.est.push_back(es);
    fl.cmd.push_back(u);
  }
  return fl;
}

// Training pairs from one flight: inputs from the estimate and the command, targets the central
// difference of the estimated velocity. Samples whose neighbours are invalid are skipped.
void samples_of(const LoggedFlight& f, const LwprInputSet& in,
                std::vector<std::array<double, 7>>* xs, std::vector<std::array<double, 3>>* ys) {
  for (size_t i = 1; i + 1 < f.t_s.size(); ++i) {
    if (std::abs(f.t_s[i + 1] - f.t_s[i - 1] - 2 * kLogDt) > 1e-6) continue;
    bool ok = true;
    for (size_t j = i - 1; j <= i + 1; ++j) {
      for (int k = 0; k < kStateDim; ++k) ok = ok && std::isfinite(f.est[j][k]);
    }
    if (!ok) continue;
    float x[kStateDim], u[kControlDim], feat[kMaxLwprInputs];
    for (int k = 0; k < kStateDim; ++k) x[k] = static_cast<float>(f.est[i][k]);
    for (int c = 0; c < kControlDim; ++c) u[c] = f.cmd[i][c];
    lwpr_features(in, x, u, feat);
    std::array<double, 7> xa{};
    for (int k = 0; k < in.n; ++k) xa[static_cast<size_t>(k)] = feat[k];
    std::array<double, 3> ya;
    for (int k = 0; k < 3; ++k)
      ya[static_cast<size_t>(k)] = (f.est[i + 1][kVx + k] - f.est[i - 1][kVx + k]) / (2 * kLogDt);
    xs->push_back(xa);
    ys->push_back(ya);
  }
}

}  // namespace

LwprPruneRule parse_prune_rule(const std::string& name) {
  if (name == "narrower") return LwprPruneRule::kNarrower;
  if (name == "wider") return LwprPruneRule::kWider;
  throw std::invalid_argument("unknown prune rule '" + name + "' (expected narrower or wider)");
}

const char* prune_rule_name(LwprPruneRule r) {
  return r == LwprPruneRule::kNarrower ? "narrower" : "wider";
}

FlightLog LoggedFlight::as_truth_log() const {
  FlightLog l;
  l.t_s = t_s;
  l.x = truth;
  l.u = cmd;
  return l;
}

std::vector<LoggedFlight> read_flight_logs(const std::vector<std::string>& dirs) {
  namespace fs = std::filesystem;
  std::vector<LoggedFlight> flights;
  for (const std::string& d : dirs) {
    if (!fs::is_directory(d)) throw ConfigError(d + ": not a run folder");
    std::vector<std::string> files;
    for (const auto& e : fs::directory_iterator(d)) {
      const std::string n = e.path().filename().string();
      if (n.rfind("trial_", 0) == 0 && e.path().extension() == ".csv")
        files.push_back(e.path().string());
    }
    if (files.empty()) throw ConfigError(d + ": no trial_NN.csv logs");
    std::sort(files.begin(), files.end());
    for (const auto& f : files) flights.push_back(read_one(f));
  }
  return flights;
}

TrainReport train_lwpr_dynamics(const TrainOptions& opt, std::ostream& out,
                                std::ostream& progress) {
  if (opt.out_path.empty()) throw ConfigError("no --out model file given");
  if (opt.epochs < 1) throw ConfigError("epochs must be >= 1");
  if (!(opt.holdout_fraction >= 0.0 && opt.holdout_fraction <= 0.9))
    throw ConfigError("holdout must be in [0, 0.9]");
  LwprInputSet inputs;
  try {
    inputs = parse_lwpr_inputs(opt.inputs);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(std::string("--inputs: ") + e.what());
  }
  std::vector<LoggedFlight> flights = read_flight_logs(opt.log_dirs);
  if (flights.size() < 2)
    throw ConfigError("need at least 2 flights (at least one is held out for evaluation)");
  TrainReport rep;
  rep.holdout_flights = std::max(
      1, static_cast<int>(std::lround(opt.holdout_fraction * static_cast<double>(flights.size()))));
  rep.train_flights = static_cast<int>(flights.size()) - rep.holdout_flights;
  if (rep.train_flights < 1) throw ConfigError("no flights left for training after the hold-out");

  std::vector<std::array<double, 7>> xtr, xho;
  std::vector<std::array<double, 3>> ytr, yho;
  for (int i = 0; i < static_cast<int>(flights.size()); ++i) {
    if (i < rep.train_flights) {
      samples_of(flights[static_cast<size_t>(i)], inputs, &xtr, &ytr);
    } else {
      samples_of(flights[static_cast<size_t>(i)], inputs, &xho, &yho);
    }
  }
  rep.train_samples = static_cast<long>(xtr.size());
  rep.holdout_samples = static_cast<long>(xho.size());
  if (xtr.size() < 100 || xho.empty()) throw ConfigError("too few valid samples in the logs");

  LwprConfig cfg;
  cfg.n_in = inputs.n;
  cfg.n_out = 3;
  cfg.init_D_spherical = opt.init_d;
  cfg.init_alpha = opt.init_alpha;
  cfg.w_gen = opt.w_gen;
  cfg.penalty = opt.penalty;
  cfg.w_prune = opt.w_prune;
  cfg.prune_rule = opt.prune_rule;
  cfg.diag_only = opt.diag_only;
  // Normalize each input by its range in the training data (the reference doc's advice, lwpr.md
  // §1), but never below a physical floor: an input that barely varies (yaw on the paper task)
  // would otherwise have its noise stretched over the unit range and split the space into many RFs.
  cfg.norm_in.assign(static_cast<size_t>(inputs.n), 1.0);
  for (int k = 0; k < inputs.n; ++k) {
    double lo = 1e300, hi = -1e300;
    for (const auto& x : xtr) {
      lo = std::min(lo, x[static_cast<size_t>(k)]);
      hi = std::max(hi, x[static_cast<size_t>(k)]);
    }
    const LwprFeature f = inputs.feature[k];
    const double floor =
        f == LwprFeature::kThrust ? 0.2 : (f >= LwprFeature::kVx ? 2.0 : 1.0);  // N, m/s, rad
    cfg.norm_in[static_cast<size_t>(k)] = std::max(hi - lo, floor);
  }
  LwprDynamics dyn;
  dyn.inputs = inputs;
  std::string err;
  if (dyn.model.configure(cfg, &err) != Status::kOk) throw ConfigError("LWPR config: " + err);

  double var[3] = {};
  for (int o = 0; o < 3; ++o) {
    double m = 0;
    for (const auto& y : yho) m += y[static_cast<size_t>(o)];
    m /= static_cast<double>(yho.size());
    for (const auto& y : yho)
      var[o] += (y[static_cast<size_t>(o)] - m) * (y[static_cast<size_t>(o)] - m);
    var[o] /= static_cast<double>(yho.size());
  }
  auto holdout_nmse = [&](double nmse[3]) {
    double se[3] = {};
    for (size_t i = 0; i < xho.size(); ++i) {
      double y[3];
      if (dyn.model.predict_mean(
              std::span<const double>(xho[i].data(), static_cast<size_t>(inputs.n)), y) !=
          Status::kOk)
        continue;
      for (int o = 0; o < 3; ++o)
        se[o] += (y[o] - yho[i][static_cast<size_t>(o)]) * (y[o] - yho[i][static_cast<size_t>(o)]);
    }
    for (int o = 0; o < 3; ++o)
      nmse[o] = se[o] / static_cast<double>(xho.size()) / std::max(var[o], 1e-12);
  };

  out << "pi2rh train: " << rep.train_flights << " training flights (" << rep.train_samples
      << " samples), " << rep.holdout_flights << " held out (" << rep.holdout_samples
      << " samples); inputs " << opt.inputs
      << "; outputs x'', y'', z'' (central differences of the estimated velocity)\n";
  std::ostringstream curve;
  curve << "{\"outputs\": [\"xdd\", \"ydd\", \"zdd\"], \"inputs\": \"" << opt.inputs
        << "\", \"curve\": [";
  std::vector<size_t> order(xtr.size());
  std::iota(order.begin(), order.end(), 0);
  std::mt19937_64 rng(opt.seed);
  out << std::setw(8) << "epoch" << std::setw(10) << "samples" << std::setw(30)
      << "held-out nMSE x/y/z" << std::setw(18) << "RFs x/y/z\n";
  long seen = 0;
  bool first = true;
  const size_t report_every = std::max<size_t>(1, xtr.size() / 4);
  for (int ep = 0; ep < opt.epochs; ++ep) {
    std::shuffle(order.begin(), order.end(), rng);
    for (size_t i = 0; i < order.size(); ++i) {
      const size_t k = order[i];
      if (dyn.model.update(std::span<const double>(xtr[k].data(), static_cast<size_t>(inputs.n)),
                           ytr[k]) != Status::kOk)
        continue;
      ++seen;
      if ((i + 1) % report_every == 0 || i + 1 == order.size()) {
        double nm[3];
        holdout_nmse(nm);
        curve << (first ? "" : ", ") << std::setprecision(6) << "{\"samples\": " << seen
              << ", \"nmse\": [" << nm[0] << ", " << nm[1] << ", " << nm[2] << "], \"rfs\": ["
              << dyn.model.num_rfs(0) << ", " << dyn.model.num_rfs(1) << ", "
              << dyn.model.num_rfs(2) << "]}";
        first = false;
        progress << "\r  epoch " << ep + 1 << "/" << opt.epochs << ": " << seen << " updates, RFs "
                 << dyn.model.num_rfs(0) << "/" << dyn.model.num_rfs(1) << "/"
                 << dyn.model.num_rfs(2) << "   " << std::flush;
      }
    }
    double nm[3];
    holdout_nmse(nm);
    progress << "\r" << std::string(60, ' ') << "\r" << std::flush;
    out << std::setw(8) << ep + 1 << std::setw(10) << seen << std::fixed << std::setprecision(3)
        << std::setw(12) << nm[0] << std::setw(9) << nm[1] << std::setw(9) << nm[2] << std::setw(10)
        << dyn.model.num_rfs(0) << std::setw(4) << dyn.model.num_rfs(1) << std::setw(4)
        << dyn.model.num_rfs(2) << std::defaultfloat << "\n";
    for (int o = 0; o < 3; ++o) rep.holdout_nmse[o] = nm[o];
  }
  curve << "]}\n";
  for (int o = 0; o < 3; ++o) {
    rep.rfs[o] = dyn.model.num_rfs(o);
    rep.pruned[o] = dyn.model.n_pruned(o);
  }
  out << "receptive fields per output: x'' " << rep.rfs[0] << ", y'' " << rep.rfs[1] << ", z'' "
      << rep.rfs[2] << " (the paper: 15, 15, 24); pruned " << rep.pruned[0] << "/" << rep.pruned[1]
      << "/" << rep.pruned[2] << " (w_prune " << opt.w_prune << ", "
      << prune_rule_name(opt.prune_rule) << " removed)\n";

  save_lwpr_dynamics(opt.out_path, dyn);
  out << "wrote " << opt.out_path << "\n";
  const std::string curve_path = opt.out_path + ".curve.json";
  std::ofstream(curve_path) << curve.str();

  // Table 1 on the held-out flights: analytic vs LWPR (mean), from the true states.
  std::vector<FlightLog> held;
  for (int i = rep.train_flights; i < static_cast<int>(flights.size()); ++i)
    held.push_back(flights[static_cast<size_t>(i)].as_truth_log());
  const QuadParams params;
  LwprRolloutModel learned = make_lwpr_rollout_model(dyn, params);
  ModelStepper lwpr_step = [&learned](float* x, const float* u, float dt) {
    if (learned.wide) {
      learned.model8.step(x, u, dt, nullptr);
    } else {
      learned.model4.step(x, u, dt, nullptr);
    }
  };
  rep.table1.names = {"analytic", "LWPR"};
  rep.table1.columns = {propagation_error(held, analytic_stepper(params)),
                        propagation_error(held, lwpr_step)};
  out << "\n1-second Euler propagation error on the " << rep.holdout_flights
      << " held-out flight(s):\n";
  print_table1(out, rep.table1);
  {
    std::ofstream t(opt.out_path + ".table1.txt");
    print_table1(t, rep.table1);
  }
  out << "wrote " << curve_path << " and " << opt.out_path << ".table1.txt\n";
  if (opt.plots) {
    const int rc = run_program({"/usr/bin/python3", "tools/plot_learning_curve.py", curve_path,
                                "--out", opt.out_path + ".curve.png"},
                               "/dev/null");
    if (rc == 0) out << "plot: " << opt.out_path << ".curve.png\n";
  }
  return rep;
}

struct TrainCommand::Flags {
  CLI::App* app = nullptr;
  TrainOptions opt;
  std::string prune_rule;
  bool no_plots = false;
};

TrainCommand::TrainCommand(CLI::App& root) : f_(std::make_unique<Flags>()) {
  Flags& f = *f_;
  TrainOptions& tr = f.opt;
  CLI::App* t =
      root.add_subcommand("train", "Learn LWPR dynamics from experiment logs; print Table 1");
  f.app = t;
  t->add_option("--logs", tr.log_dirs, "run folders with trial_NN.csv logs")
      ->required()
      ->expected(1, 1000);
  t->add_option("--out", tr.out_path, "model file to write")->required();
  t->add_option("--inputs", tr.inputs, "LWPR inputs: roll,pitch,yaw,thrust[,vx,vy,vz]")
      ->capture_default_str();
  t->add_option("--epochs", tr.epochs, "passes over the training samples")
      ->check(CLI::Range(1, 1000))
      ->capture_default_str();
  t->add_option("--holdout", tr.holdout_fraction, "share of flights held out")
      ->check(CLI::Range(0.0, 0.9))
      ->capture_default_str();
  t->add_option("--init-d", tr.init_d, "LWPR initial distance metric (spherical)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  t->add_option("--init-alpha", tr.init_alpha, "LWPR distance-metric learning rate")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  t->add_option("--w-gen", tr.w_gen, "LWPR activation threshold for a new receptive field")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  t->add_option("--penalty", tr.penalty, "LWPR smoothness penalty")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  t->add_option("--w-prune", tr.w_prune,
                "LWPR pruning threshold on the second-highest activation (>= 1: never prune)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  f.prune_rule = prune_rule_name(tr.prune_rule);
  t->add_option("--prune-rule", f.prune_rule,
                "which of two overlapping receptive fields pruning removes: narrower | wider")
      ->check(CLI::IsMember({"narrower", "wider"}))
      ->capture_default_str();
  t->add_option("--seed", tr.seed, "shuffle seed")->capture_default_str();
  t->add_flag("--no-plots", f.no_plots, "do not draw the learning-curve PNG");
}

TrainCommand::~TrainCommand() = default;

bool TrainCommand::parsed() const { return f_->app->parsed(); }

int TrainCommand::run() const {
  TrainOptions tr = f_->opt;
  tr.plots = !f_->no_plots;
  tr.prune_rule = parse_prune_rule(f_->prune_rule);
  train_lwpr_dynamics(tr, std::cout, std::cerr);
  return kExitOk;
}

}  // namespace pi2rh
