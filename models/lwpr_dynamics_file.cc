#include "models/lwpr_dynamics_file.h"

#include <fstream>
#include <sstream>
#include <stdexcept>
#include <vector>

#include "learning/lwpr_flat_export.h"

namespace pi2rh {
namespace {

constexpr const char* kMagic = "pi2rh-lwpr-dynamics";
const char* kFeatureNames[kMaxLwprInputs] = {"roll", "pitch", "yaw", "thrust", "vx", "vy", "vz"};

}  // namespace

LwprInputSet parse_lwpr_inputs(const std::string& csv) {
  LwprInputSet s;
  s.n = 0;
  std::stringstream ss(csv);
  std::string item;
  while (std::getline(ss, item, ',')) {
    int f = -1;
    for (int i = 0; i < kMaxLwprInputs; ++i) {
      if (item == kFeatureNames[i]) f = i;
    }
    if (f < 0)
      throw std::invalid_argument("unknown LWPR input '" + item +
                                  "' (expected roll, pitch, yaw, thrust, vx, vy, vz)");
    for (int i = 0; i < s.n; ++i) {
      if (static_cast<int>(s.feature[i]) == f)
        throw std::invalid_argument("LWPR input '" + item + "' given twice");
    }
    if (s.n == kMaxLwprInputs) throw std::invalid_argument("too many LWPR inputs");
    s.feature[s.n++] = static_cast<LwprFeature>(f);
  }
  if (s.n == 0) throw std::invalid_argument("no LWPR inputs given");
  return s;
}

std::string format_lwpr_inputs(const LwprInputSet& s) {
  std::string r;
  for (int i = 0; i < s.n; ++i) {
    if (i) r += ',';
    r += kFeatureNames[static_cast<int>(s.feature[i])];
  }
  return r;
}

void save_lwpr_dynamics(const std::string& path, const LwprDynamics& d) {
  const std::vector<std::uint8_t> bytes = d.model.to_bytes();
  std::ofstream f(path, std::ios::binary);
  if (!f) throw LwprFileError(path + ": cannot open for writing");
  f << kMagic << ' ' << kLwprDynamicsFileVersion << '\n'
    << "inputs " << format_lwpr_inputs(d.inputs) << '\n'
    << "outputs xdd,ydd,zdd\n"
    << "lwpr_bytes " << bytes.size() << '\n';
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!f) throw LwprFileError(path + ": write failed");
}

LwprDynamics load_lwpr_dynamics(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw LwprFileError(path + ": cannot open (missing file?)");
  auto bad = [&](const std::string& why) { return LwprFileError(path + ": " + why); };
  std::string magic, key, value;
  int version = 0;
  if (!(f >> magic >> version) || magic != kMagic) throw bad("not a pi2rh LWPR dynamics file");
  if (version > kLwprDynamicsFileVersion) {
    throw bad("format version " + std::to_string(version) + " is newer than this build reads (" +
              std::to_string(kLwprDynamicsFileVersion) + ")");
  }
  if (version < 1) throw bad("bad format version");
  LwprDynamics d;
  if (!(f >> key >> value) || key != "inputs") throw bad("missing 'inputs' line");
  try {
    d.inputs = parse_lwpr_inputs(value);
  } catch (const std::invalid_argument& e) {
    throw bad(e.what());
  }
  if (!(f >> key >> value) || key != "outputs" || value != "xdd,ydd,zdd")
    throw bad("missing or unexpected 'outputs' line");
  std::size_t n = 0;
  if (!(f >> key >> n) || key != "lwpr_bytes" || n == 0 || n > (1u << 30))
    throw bad("missing 'lwpr_bytes' line");
  f.get();  // the newline
  std::vector<std::uint8_t> bytes(n);
  f.read(reinterpret_cast<char*>(bytes.data()), static_cast<std::streamsize>(n));
  if (static_cast<std::size_t>(f.gcount()) != n)
    throw bad("truncated: expected " + std::to_string(n) + " model bytes");
  try {
    d.model = Lwpr::from_bytes(bytes);
  } catch (const std::exception& e) {
    throw bad(std::string("LWPR model: ") + e.what());
  }
  if (d.model.n_in() != d.inputs.n || d.model.n_out() != 3)
    throw bad("model dimensions do not match the header");
  return d;
}

LwprRolloutModel make_lwpr_rollout_model(const LwprDynamics& d, const QuadParams& params) {
  LwprRolloutModel r;
  std::string err;
  if (d.inputs.n <= 4) {
    r.flat4 = std::make_unique<LwprFlatQuad4>();
    if (export_lwpr_flat(d.model, *r.flat4, &err) != Status::kOk)
      throw std::runtime_error("LWPR export: " + err);
    r.model4 = LwprModel4{params, d.inputs, r.flat4.get()};
  } else {
    r.wide = true;
    r.flat8 = std::make_unique<LwprFlatQuad8>();
    if (export_lwpr_flat(d.model, *r.flat8, &err) != Status::kOk)
      throw std::runtime_error("LWPR export: " + err);
    r.model8 = LwprModel8{params, d.inputs, r.flat8.get()};
  }
  return r;
}

}  // namespace pi2rh
